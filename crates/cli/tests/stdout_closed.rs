//! A reader that goes away early (`radar-slam ... | head -1`) must not turn into a panic or a
//! failure exit: the command finishes quietly.

use std::process::{Command, Stdio};

#[test]
fn printing_into_a_closed_pipe_is_not_a_panic() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_radar-slam"))
        .args(["config", "--print-default"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before the child has started writing: every write then fails with EPIPE.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {err}", out.status);
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        !err.contains("warning"),
        "a closed pipe is not worth a warning: {err}"
    );
}
