//! `radar-slam simulate`: simulate a realistic radar traversal into a folder in the Oxford layout.

/// Arguments of `radar-slam simulate`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `radar-slam simulate`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`radar-slam simulate` is not available yet")
}
