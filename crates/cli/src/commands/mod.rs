//! One module per subcommand: an `Args` struct (clap) and a `run` function.

pub mod calibrate;
pub mod cart;
pub mod config;
pub mod demo;
pub mod eval;
pub mod info;
pub mod listen;
pub mod map;
pub mod odometry;
pub mod pgo;
pub mod run;
pub mod run_ipc;
pub mod run_map;
pub mod simulate;
