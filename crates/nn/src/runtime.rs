//! Finding and initialising ONNX Runtime at run time (DESIGN.md section 6).
//!
//! `ort` is built with `load-dynamic`: nothing is downloaded or linked at build time, and the
//! shared library is located when the first model is loaded, in this order:
//!
//! 1. `ORT_DYLIB_PATH` (a file path; when set it must exist, it is never silently skipped);
//! 2. next to the running executable (`libonnxruntime.so`, `.so.1`, `.so.1.*`);
//! 3. a project `.venv` in the current folder, the executable's folder or any of their
//!    ancestors (`.venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.1.*`),
//!    as `scripts/setup-python.sh` creates it;
//! 4. the `onnxruntime` Python package that `python3` imports.
//!
//! Otherwise [`NnError::RuntimeNotFound`] lists what was searched and how to install it.
//! The runtime is initialised once per process ([`ensure_onnxruntime`]).

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use ort::environment::Environment;

use crate::error::{NnError, Result};

/// The environment variable that names the ONNX Runtime library explicitly.
pub const DYLIB_ENV: &str = "ORT_DYLIB_PATH";

/// Where to look for the ONNX Runtime shared library. [`RuntimeSearch::from_environment`]
/// fills it from the process; tests build one by hand.
#[derive(Debug, Clone, Default)]
pub struct RuntimeSearch {
    /// An explicit library path (`ORT_DYLIB_PATH`); when set, it must be a file.
    pub dylib_override: Option<PathBuf>,
    /// The folder of the running executable, searched for the library itself.
    pub exe_dir: Option<PathBuf>,
    /// Folders whose ancestors (the folder itself first) are searched for `.venv`.
    pub project_dirs: Vec<PathBuf>,
    /// The Python interpreter asked where `onnxruntime` is installed (`python3`); `None` skips it.
    pub python: Option<OsString>,
}

impl RuntimeSearch {
    /// The search of this process: `ORT_DYLIB_PATH`, the executable's folder, the current
    /// folder and the executable's folder for `.venv`, then `python3`.
    pub fn from_environment() -> Self {
        let exe_dir = std::env::current_exe()
            .ok()
            .and_then(|exe| exe.parent().map(Path::to_path_buf));
        let mut project_dirs = Vec::new();
        if let Ok(cwd) = std::env::current_dir() {
            project_dirs.push(cwd);
        }
        project_dirs.extend(exe_dir.clone());
        Self {
            dylib_override: std::env::var_os(DYLIB_ENV)
                .filter(|v| !v.is_empty())
                .map(PathBuf::from),
            exe_dir,
            project_dirs,
            python: Some(OsString::from("python3")),
        }
    }

    /// The library to load, trying the places in the documented order.
    ///
    /// # Errors
    /// [`NnError::RuntimeLoad`] when `ORT_DYLIB_PATH` names a file that does not exist;
    /// [`NnError::RuntimeNotFound`] (listing every place searched) when nothing is found.
    pub fn locate(&self) -> Result<PathBuf> {
        if let Some(path) = &self.dylib_override {
            if path.is_file() {
                return Ok(path.clone());
            }
            return Err(NnError::RuntimeLoad {
                path: path.clone(),
                reason: format!("{DYLIB_ENV} names a file that does not exist"),
            });
        }
        let mut searched = vec![format!("{DYLIB_ENV} (not set)")];
        if let Some(dir) = &self.exe_dir {
            if let Some(lib) = library_in(dir) {
                return Ok(lib);
            }
            searched.push(format!("next to the executable in {}", dir.display()));
        }
        let mut seen = Vec::new();
        for start in &self.project_dirs {
            for dir in start.ancestors() {
                let venv = dir.join(".venv");
                if seen.contains(&venv) {
                    continue;
                }
                if let Some(lib) = venv_library(&venv) {
                    return Ok(lib);
                }
                seen.push(venv);
            }
        }
        if let Some(first) = self.project_dirs.first() {
            searched.push(format!(
                "a .venv with the onnxruntime wheel in {} or its parents",
                first.display()
            ));
        }
        if let Some(python) = &self.python {
            match python_package_dir(python) {
                Ok(dir) => match library_in(&dir.join("capi")) {
                    Some(lib) => return Ok(lib),
                    None => searched.push(format!(
                        "{}: onnxruntime at {} has no library in capi/",
                        python.to_string_lossy(),
                        dir.display()
                    )),
                },
                Err(why) => searched.push(format!("{}: {why}", python.to_string_lossy())),
            }
        }
        Err(NnError::RuntimeNotFound { searched })
    }
}

/// The library file names ONNX Runtime wheels ship on this platform: exact names first,
/// then a versioned prefix/suffix pair.
#[cfg(target_os = "windows")]
const LIB_NAMES: (&[&str], &str, &str) = (&["onnxruntime.dll"], "onnxruntime.", ".dll");
#[cfg(target_os = "macos")]
const LIB_NAMES: (&[&str], &str, &str) = (&["libonnxruntime.dylib"], "libonnxruntime.1.", ".dylib");
#[cfg(not(any(target_os = "windows", target_os = "macos")))]
const LIB_NAMES: (&[&str], &str, &str) = (
    &["libonnxruntime.so", "libonnxruntime.so.1"],
    "libonnxruntime.so.1.",
    "",
);

/// The ONNX Runtime library in `dir`: an exact name, else the highest versioned one.
fn library_in(dir: &Path) -> Option<PathBuf> {
    let (exact, prefix, suffix) = LIB_NAMES;
    if let Some(path) = exact.iter().map(|n| dir.join(n)).find(|p| p.is_file()) {
        return Some(path);
    }
    let mut versioned: Vec<(Vec<u64>, PathBuf)> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok())
        .filter_map(|entry| {
            let name = entry.file_name().into_string().ok()?;
            let version = name.strip_prefix(prefix)?.strip_suffix(suffix)?;
            let parts = version
                .split('.')
                .map(|p| p.parse::<u64>().ok())
                .collect::<Option<Vec<_>>>()?;
            entry.path().is_file().then(|| (parts, entry.path()))
        })
        .collect();
    versioned.sort();
    versioned.pop().map(|(_, path)| path)
}

/// The library inside a virtual environment's `onnxruntime` wheel, if installed.
fn venv_library(venv: &Path) -> Option<PathBuf> {
    // Windows venvs use Lib/site-packages; Unix ones lib/pythonX.Y/site-packages.
    let windows = library_in(&venv.join("Lib/site-packages/onnxruntime/capi"));
    let unix = std::fs::read_dir(venv.join("lib"))
        .ok()
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("python"))
        .find_map(|e| library_in(&e.path().join("site-packages/onnxruntime/capi")));
    unix.or(windows)
}

/// Asks `python` where its `onnxruntime` package is.
fn python_package_dir(python: &OsString) -> std::result::Result<PathBuf, String> {
    let output = Command::new(python)
        .args([
            "-c",
            "import os, onnxruntime; print(os.path.dirname(onnxruntime.__file__))",
        ])
        .output()
        .map_err(|e| format!("not runnable ({e})"))?;
    if !output.status.success() {
        return Err("cannot import onnxruntime".into());
    }
    let dir = String::from_utf8_lossy(&output.stdout).trim().to_string();
    if dir.is_empty() {
        return Err("printed no onnxruntime location".into());
    }
    Ok(PathBuf::from(dir))
}

/// The process-wide runtime: the library it came from and the ort environment.
struct Runtime {
    library: PathBuf,
    environment: Environment,
}

static RUNTIME: OnceLock<std::result::Result<Runtime, NnError>> = OnceLock::new();

fn runtime() -> Result<&'static Runtime> {
    RUNTIME
        .get_or_init(|| {
            let library = RuntimeSearch::from_environment().locate()?;
            let load_error = |reason: String| NnError::RuntimeLoad {
                path: library.clone(),
                reason,
            };
            let builder = ort::init_from(&library).map_err(|e| load_error(e.to_string()))?;
            let environment = builder
                .with_name("radar-slam")
                .build()
                .map_err(|e| load_error(e.to_string()))?;
            Ok(Runtime {
                library,
                environment,
            })
        })
        .as_ref()
        .map_err(Clone::clone)
}

/// Finds and initialises ONNX Runtime once per process; returns the library file in use.
/// Later calls return the first call's result without searching again.
///
/// # Errors
/// [`NnError::RuntimeNotFound`] with installation advice, or [`NnError::RuntimeLoad`] when
/// the library found cannot be loaded (for example an ONNX Runtime older than 1.31).
pub fn ensure_onnxruntime() -> Result<PathBuf> {
    runtime().map(|r| r.library.clone())
}

/// The process-wide ort environment, initialising it first if needed.
pub(crate) fn environment() -> Result<&'static Environment> {
    runtime().map(|r| &r.environment)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn touch(path: &Path) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, b"").unwrap();
    }

    fn bare(project: &Path) -> RuntimeSearch {
        RuntimeSearch {
            dylib_override: None,
            exe_dir: None,
            project_dirs: vec![project.to_path_buf()],
            python: None,
        }
    }

    #[test]
    fn nothing_found_says_how_to_install() {
        let dir = tempfile::tempdir().unwrap();
        let err = bare(dir.path()).locate().unwrap_err();
        let message = err.to_string();
        assert!(matches!(err, NnError::RuntimeNotFound { .. }), "{message}");
        assert!(message.contains("scripts/setup-python.sh"), "{message}");
        assert!(message.contains("ORT_DYLIB_PATH"), "{message}");
    }

    #[test]
    fn missing_override_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("nope/libonnxruntime.so");
        let search = RuntimeSearch {
            dylib_override: Some(missing.clone()),
            ..bare(dir.path())
        };
        let message = search.locate().unwrap_err().to_string();
        assert!(
            message.contains(&missing.display().to_string()),
            "{message}"
        );
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn venv_in_an_ancestor_is_found_and_highest_version_wins() {
        let dir = tempfile::tempdir().unwrap();
        let capi = dir
            .path()
            .join(".venv/lib/python3.11/site-packages/onnxruntime/capi");
        touch(&capi.join("libonnxruntime.so.1.9.0"));
        touch(&capi.join("libonnxruntime.so.1.32.0"));
        touch(&capi.join("libonnxruntime_providers_shared.so"));
        let deep = dir.path().join("a/b/c");
        std::fs::create_dir_all(&deep).unwrap();
        let found = bare(&deep).locate().unwrap();
        assert_eq!(found, capi.join("libonnxruntime.so.1.32.0"));
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn next_to_executable_comes_before_venv() {
        let dir = tempfile::tempdir().unwrap();
        touch(&dir.path().join("bin/libonnxruntime.so.1"));
        touch(
            &dir.path().join(
                ".venv/lib/python3.12/site-packages/onnxruntime/capi/libonnxruntime.so.1.20.1",
            ),
        );
        let search = RuntimeSearch {
            exe_dir: Some(dir.path().join("bin")),
            ..bare(dir.path())
        };
        assert_eq!(
            search.locate().unwrap(),
            dir.path().join("bin/libonnxruntime.so.1")
        );
    }
}
