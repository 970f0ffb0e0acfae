//! `radar-slam`: radar odometry and SLAM for spinning FMCW radar in the Oxford Radar RobotCar
//! format. Each subcommand lives in its own module under `commands/`.

/// `println!` for what a command prints on stdout, minus the panic when the reader has gone:
/// `radar-slam eval ... | head` stops quietly and a run whose stdout was closed still finishes
/// its files (see [`say_args`]).
macro_rules! say {
    () => {
        $crate::say_args(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::say_args(format_args!("{}\n", format_args!($($arg)*)))
    };
}

mod commands;
use radar_session::output;

use clap::{Parser, Subcommand};

/// Writes formatted text to stdout. A closed pipe is not an error for a command whose product
/// is its files or whose reader asked for only the first lines; any other failure to write is
/// reported once on stderr rather than aborting work already under way.
pub(crate) fn say_args(args: std::fmt::Arguments<'_>) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.flush()) {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("warning: writing to stdout: {e}");
        }
    }
}

/// Radar odometry and SLAM for spinning FMCW radar (Oxford Radar RobotCar format).
#[derive(Parser)]
#[command(name = "radar-slam", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Summarise a dataset folder: scans, time span, geometry, gt coverage, problems.
    Info(commands::info::Args),
    /// Convert one polar scan to a Cartesian image (16-bit PNG or f32 .npy).
    Cart(commands::cart::Args),
    /// Simulate a realistic radar traversal into a folder in the Oxford layout.
    Simulate(commands::simulate::Args),
    /// Radar odometry over a dataset, written as a gt-format CSV with covariances.
    Odometry(commands::odometry::Args),
    /// Evaluate poses against ground truth: KITTI drift, ATE, per-frame errors.
    Eval(commands::eval::Args),
    /// Tune the softmax temperature so covariances are calibrated against gt.
    Calibrate(commands::calibrate::Args),
    /// Optimise a 2D pose graph (g2o format).
    Pgo(commands::pgo::Args),
    /// Run the full SLAM pipeline on a dataset and write every output.
    Run(commands::run::Args),
    /// Simulate a short urban drive, run SLAM on it, evaluate and show the outputs.
    Demo(commands::demo::Args),
    /// Print or check the pipeline configuration.
    Config(commands::config::Args),
    /// Print poses published over shared memory by `radar-slam run --publish`.
    Listen(commands::listen::Args),
    /// Radar maps: build one from a drive, localise a drive against one, info, export.
    Map(commands::map::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info(a) => commands::info::run(a),
        Command::Cart(a) => commands::cart::run(a),
        Command::Simulate(a) => commands::simulate::run(a),
        Command::Odometry(a) => commands::odometry::run(a),
        Command::Eval(a) => commands::eval::run(a),
        Command::Calibrate(a) => commands::calibrate::run(a),
        Command::Pgo(a) => commands::pgo::run(a),
        Command::Run(a) => commands::run::run(a),
        Command::Demo(a) => commands::demo::run(a),
        Command::Config(a) => commands::config::run(a),
        Command::Listen(a) => commands::listen::run(a),
        Command::Map(a) => commands::map::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // One line: the error and its causes, never a panic trace.
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
