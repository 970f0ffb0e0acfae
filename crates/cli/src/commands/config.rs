//! `radar-slam config`: print the default configuration (commented TOML) or check a file.

use std::path::PathBuf;

use crate::output::settings::RunConfig;

/// Arguments of `radar-slam config`.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("action").required(true).args(["print_default", "check"])))]
pub struct Args {
    /// Print the default configuration, every key with a comment, as TOML.
    #[arg(long)]
    pub print_default: bool,
    /// Check a configuration file: unknown keys, wrong types and out-of-range values are
    /// reported with the key's name.
    #[arg(long, value_name = "FILE")]
    pub check: Option<PathBuf>,
}

/// Runs `radar-slam config`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.print_default {
        crate::say_args(format_args!("{}", RunConfig::documented_default()?));
    }
    if let Some(path) = args.check {
        RunConfig::read(&path)?;
        say!("{}: ok", path.display());
    }
    Ok(())
}
