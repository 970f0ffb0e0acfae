//! `radar-slam listen`: print poses published over shared memory by `radar-slam run --publish`.

/// Arguments of `radar-slam listen`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `radar-slam listen`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`radar-slam listen` is not available yet")
}
