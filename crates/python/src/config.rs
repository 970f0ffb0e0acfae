//! Configurations from Python: `None` (the defaults), a TOML file path, or a dict with the
//! file's structure (converted to TOML, so the same parser checks keys and values).

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::to_py;

/// Where a configuration came from, and its TOML text.
pub(crate) enum ConfigText {
    /// The defaults.
    Default,
    /// A file: its path (for messages) and text.
    File(PathBuf, String),
    /// A dict, as JSON (the Python `json` module's text).
    Dict(String),
}

impl ConfigText {
    /// Reads `config`: `None`, a path (`str` or `os.PathLike`) or a dict.
    pub(crate) fn from_py(config: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let Some(config) = config.filter(|c| !c.is_none()) else {
            return Ok(ConfigText::Default);
        };
        if config.is_instance_of::<PyDict>() {
            let json: String = config
                .py()
                .import("json")?
                .call_method1("dumps", (config,))?
                .extract()?;
            return Ok(ConfigText::Dict(json));
        }
        if config.is_instance_of::<PyString>() || config.hasattr("__fspath__")? {
            let path: PathBuf = config.extract()?;
            let text = std::fs::read_to_string(&path)
                .map_err(|e| to_py(anyhow::Error::new(e).context(path.display().to_string())))?;
            return Ok(ConfigText::File(path, text));
        }
        Err(pyo3::exceptions::PyTypeError::new_err(
            "config must be None, a dict or the path of a TOML file",
        ))
    }

    /// Parses a TOML configuration with `parse` (defaults when there is none; a dict is
    /// converted to TOML first); a file's errors name it.
    pub(crate) fn parse<T: Default>(
        &self,
        parse: impl Fn(&str) -> anyhow::Result<T>,
    ) -> PyResult<T> {
        match self {
            ConfigText::Dict(json) => parse(&json_to_toml(json).map_err(to_py)?).map_err(to_py),
            _ => self.parse_json(parse),
        }
    }

    /// Parses a configuration with `parse`, a dict as JSON (the simulator's format).
    pub(crate) fn parse_json<T: Default>(
        &self,
        parse: impl Fn(&str) -> anyhow::Result<T>,
    ) -> PyResult<T> {
        match self {
            ConfigText::Default => Ok(T::default()),
            ConfigText::File(path, text) => {
                parse(text).map_err(|e| to_py(e.context(path.display().to_string())))
            }
            ConfigText::Dict(json) => parse(json).map_err(to_py),
        }
    }
}

/// The default run configuration as TOML with a comment on every key
/// (`radar-slam config --print-default`).
#[pyfunction]
pub(crate) fn default_config() -> PyResult<String> {
    radar_session::RunConfig::documented_default().map_err(to_py)
}

/// A JSON object as a TOML document.
fn json_to_toml(json: &str) -> anyhow::Result<String> {
    let value: serde_json::Value = serde_json::from_str(json)?;
    let value =
        toml::Value::try_from(value).map_err(|e| anyhow::anyhow!("configuration dict: {e}"))?;
    toml::to_string(&value).map_err(|e| anyhow::anyhow!("configuration dict: {e}"))
}
