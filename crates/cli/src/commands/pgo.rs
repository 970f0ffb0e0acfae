//! `radar-slam pgo`: optimise a 2D pose graph (g2o format) and report chi2, iterations and
//! time; optionally write the optimised graph.

use std::path::PathBuf;

use anyhow::Context as _;
use radar_pose_graph::{
    g2o, outliers, Algorithm, Initialisation, OptimizationReport, OptimizerConfig,
    OutlierRejectionConfig, ResidualForm, RobustKernel,
};
use serde::Serialize;

/// Robust kernel choice on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Robust {
    /// Plain least squares.
    None,
    /// Huber kernel (width `--kernel-width`).
    Huber,
    /// Cauchy kernel (width `--kernel-width`).
    Cauchy,
    /// Dynamic covariance scaling (`phi` = `--kernel-width`).
    Dcs,
}

/// Optimiser choice on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Method {
    /// Levenberg-Marquardt.
    Lm,
    /// Gauss-Newton.
    Gn,
}

/// Initial guess choice on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Init {
    /// Solve from both `file` and `chordal` and keep the lower final cost (the default:
    /// neither start reaches the lower minimum on every graph).
    Best,
    /// The file's vertices (or the odometry composition when there are none).
    File,
    /// Chordal relaxation of the rotations, then linear translations.
    Chordal,
}

/// Residual choice on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Residual {
    /// g2o's t2v(Z^-1 Xi^-1 Xj).
    G2o,
    /// GTSAM's Logmap(Z^-1 Xi^-1 Xj).
    Logmap,
}

/// Arguments of `radar-slam pgo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Input graph (g2o: VERTEX_SE2 / EDGE_SE2).
    pub graph: PathBuf,
    /// Write the optimised graph here (g2o).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Robust kernel applied to loop closures.
    #[arg(long, value_enum, default_value_t = Robust::None)]
    pub robust: Robust,
    /// Kernel width (Huber delta / Cauchy c in whitened units, DCS phi in chi2 units).
    #[arg(long, default_value_t = 1.0)]
    pub kernel_width: f64,
    /// Reject inconsistent loop closures: DCS solve, chi2 check, least-squares refinement.
    #[arg(long)]
    pub reject_outliers: bool,
    /// Add this many random wrong loop closures per true one before optimising (robustness
    /// demonstration; e.g. 0.5).
    #[arg(long, default_value_t = 0.0)]
    pub inject_outliers: f64,
    /// Optimiser.
    #[arg(long, value_enum, default_value_t = Method::Lm)]
    pub method: Method,
    /// Initial guess (`best` tries `file` and `chordal` and keeps the lower minimum; the JSON
    /// output's `initialisation` says which one it was).
    #[arg(long, value_enum, default_value_t = Init::Best)]
    pub init: Init,
    /// Error map of the edges.
    #[arg(long, value_enum, default_value_t = Residual::G2o)]
    pub residual: Residual,
    /// Maximum iterations.
    #[arg(long, default_value_t = 100)]
    pub max_iterations: usize,
    /// Print one JSON object on stdout and nothing else there.
    #[arg(long)]
    pub json: bool,
}

/// The JSON output of `radar-slam pgo --json`.
#[derive(Serialize)]
struct Output {
    file: String,
    nodes: usize,
    edges: usize,
    method: String,
    /// The start the result came from: `file` or `chordal`.
    initialisation: &'static str,
    initial_chi2: f64,
    final_chi2: f64,
    chi2_before_initialisation: f64,
    iterations: usize,
    factorisations: usize,
    time_ms: f64,
    stop_reason: String,
    converged: bool,
    injected_outliers: usize,
    rejected_loop_closures: Option<usize>,
    rejected_injected: Option<usize>,
}

/// Runs `radar-slam pgo`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (mut graph, ids) = g2o::read_with_ids(&args.graph)?;
    let width = args.kernel_width;
    let kernel = match args.robust {
        Robust::None => RobustKernel::None,
        Robust::Huber => RobustKernel::Huber { delta: width },
        Robust::Cauchy => RobustKernel::Cauchy { c: width },
        Robust::Dcs => RobustKernel::Dcs { phi: width },
    };
    let config = OptimizerConfig {
        algorithm: match args.method {
            Method::Lm => Algorithm::LevenbergMarquardt,
            Method::Gn => Algorithm::GaussNewton,
        },
        max_iterations: args.max_iterations,
        residual: match args.residual {
            Residual::G2o => ResidualForm::G2o,
            Residual::Logmap => ResidualForm::Logmap,
        },
        loop_closure_kernel: kernel,
        initialisation: match args.init {
            Init::Best => Initialisation::Best,
            Init::File => Initialisation::Current,
            Init::Chordal => Initialisation::Chordal,
        },
        ..OptimizerConfig::default()
    };
    if !(args.inject_outliers.is_finite() && args.inject_outliers >= 0.0) {
        anyhow::bail!(
            "--inject-outliers must be >= 0, got {}",
            args.inject_outliers
        );
    }
    let closures = graph
        .edges()
        .filter(|(_, e)| e.kind == radar_pose_graph::EdgeKind::LoopClosure)
        .count();
    let count = (closures as f64 * args.inject_outliers).round() as usize;
    let injected = if count > 0 {
        outliers::inject_false_loop_closures(&mut graph, count, 1)?
    } else {
        Vec::new()
    };
    let (report, rejected): (OptimizationReport, Option<Vec<_>>) = if args.reject_outliers {
        let r = graph.optimise_rejecting_outliers(&config, &OutlierRejectionConfig::default())?;
        let mut total = r.refined.clone();
        total.time = r.total_time;
        total.iterations += r.robust.iterations;
        total.factorisations += r.robust.factorisations;
        total.initial_chi2 = r.robust.initial_chi2;
        total.chi2_before_initialisation = r.robust.chi2_before_initialisation;
        (total, Some(r.rejected))
    } else {
        (graph.optimise(&config)?, None)
    };
    if let Some(out) = &args.output {
        g2o::write_with_ids(out, &graph, Some(&ids))
            .with_context(|| format!("writing {}", out.display()))?;
    }
    let rejected_injected = rejected
        .as_ref()
        .map(|r| r.iter().filter(|id| injected.contains(id)).count());
    let output = Output {
        file: args.graph.display().to_string(),
        nodes: graph.node_count(),
        edges: graph.edge_count(),
        method: format!("{:?}", config.algorithm),
        initialisation: match report.initialisation {
            Initialisation::Chordal => "chordal",
            _ => "file",
        },
        initial_chi2: report.initial_chi2,
        final_chi2: report.final_chi2,
        chi2_before_initialisation: report.chi2_before_initialisation,
        iterations: report.iterations,
        factorisations: report.factorisations,
        time_ms: report.time.as_secs_f64() * 1e3,
        stop_reason: format!("{:?}", report.stop_reason),
        converged: report.converged(),
        injected_outliers: injected.len(),
        rejected_loop_closures: rejected.as_ref().map(Vec::len),
        rejected_injected,
    };
    if args.json {
        say!("{}", serde_json::to_string(&output)?);
    } else {
        say!(
            "graph         {} ({} nodes, {} edges)",
            output.file,
            output.nodes,
            output.edges
        );
        say!("init          {}", output.initialisation);
        if report.initialisation == Initialisation::Chordal {
            say!("chi2 (file)   {:.6}", output.chi2_before_initialisation);
        }
        say!("initial chi2  {:.6}", output.initial_chi2);
        say!("final chi2    {:.6}", output.final_chi2);
        say!(
            "iterations    {} ({} factorisations, {})",
            output.iterations,
            output.factorisations,
            output.stop_reason
        );
        say!("time          {:.2} ms", output.time_ms);
        if let Some(r) = output.rejected_loop_closures {
            say!(
                "rejected      {r} loop closures ({} of {} injected)",
                output.rejected_injected.unwrap_or(0),
                output.injected_outliers
            );
        }
        if let Some(out) = &args.output {
            say!("written       {}", out.display());
        }
    }
    Ok(())
}
