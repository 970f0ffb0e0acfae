//! Optimises g2o files and prints one line per file: chi2 before/after, iterations, time.
//!
//! `cargo run --release -p radar-pose-graph --example pgo_table -- [--method gn|lm]
//! [--init chordal|file] [--logmap] [--repeat N] [--json] FILE...` (`--json`: one JSON object
//! per file with the fields `benches/gtsam_bench.py` reads, like `radar-slam pgo --json`).

use radar_pose_graph::{g2o, Algorithm, Initialisation, OptimizerConfig, ResidualForm};

fn main() {
    let mut config = OptimizerConfig::default();
    let mut repeat = 1;
    let mut json = false;
    let mut files = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--gn" => config.algorithm = Algorithm::GaussNewton,
            "--chordal" => config.initialisation = Initialisation::Chordal,
            "--json" => json = true,
            "--marquardt" => config.lm.diagonal_damping = true,
            "--tolerance" => {
                let t = args.next().and_then(|v| v.parse().ok()).unwrap_or(1e-5);
                config.relative_tolerance = t;
                config.absolute_tolerance = t;
            }
            "--method" => {
                if args.next().as_deref() == Some("gn") {
                    config.algorithm = Algorithm::GaussNewton;
                }
            }
            "--init" => {
                if args.next().as_deref() == Some("chordal") {
                    config.initialisation = Initialisation::Chordal;
                }
            }
            "--logmap" => config.residual = ResidualForm::Logmap,
            "--repeat" => repeat = args.next().and_then(|v| v.parse().ok()).unwrap_or(1),
            f => files.push(f.to_string()),
        }
    }
    for f in files {
        let graph = match g2o::read(&f) {
            Ok(g) => g,
            Err(e) => {
                println!("{f}: {e}");
                continue;
            }
        };
        let mut best = None;
        for _ in 0..repeat {
            let mut g = graph.clone();
            match g.optimise(&config) {
                Ok(r) => {
                    let other = match config.residual {
                        ResidualForm::G2o => g.chi2(ResidualForm::Logmap),
                        ResidualForm::Logmap => g.chi2(ResidualForm::G2o),
                    };
                    let ms = r.time.as_secs_f64() * 1e3;
                    if best.as_ref().is_none_or(|(b, _, _): &(f64, _, _)| ms < *b) {
                        best = Some((ms, r, other));
                    }
                }
                Err(e) => {
                    println!("{f}: {e}");
                    break;
                }
            }
        }
        if let Some((ms, r, other)) = best {
            if json {
                println!(
                    "{{\"file\":\"{f}\",\"initial_chi2\":{},\"final_chi2\":{},\"iterations\":{},\"time_ms\":{ms}}}",
                    r.initial_chi2, r.final_chi2, r.iterations
                );
                continue;
            }
            println!(
                "{:<24} init {:>14.4} final {:>12.4} (other form {:>12.4}) iters {:>3} fact {:>3} {:>9.2} ms (symbolic {:.2} ms, L nnz {}) {:?}",
                std::path::Path::new(&f).file_name().unwrap_or_default().to_string_lossy(),
                r.initial_chi2,
                r.final_chi2,
                other,
                r.iterations,
                r.factorisations,
                ms,
                r.symbolic_time.as_secs_f64() * 1e3,
                r.factor_nnz,
                r.stop_reason
            );
        }
    }
}
