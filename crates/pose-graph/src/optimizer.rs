//! Optimiser configuration and report (the public face of [`crate::PoseGraph::optimise`]).

use std::time::Duration;

use crate::kernel::RobustKernel;

/// The nonlinear least-squares method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Algorithm {
    /// Gauss-Newton: full steps, stops when the cost goes up (keeping the better state).
    GaussNewton,
    /// Levenberg-Marquardt: damped steps `(H + lambda I) dx = -b` with Nielsen's trust-region
    /// update of `lambda` from the gain ratio (as g2o).
    #[default]
    LevenbergMarquardt,
}

/// Which error map turns the relative-pose error `E = Z^-1 X_i^-1 X_j` into a 3-vector.
///
/// The reference minima quoted for the benchmark files (`CSAIL 40.55`, `M3500 137.91`, ...)
/// are GTSAM's (`2 x error`, `Logmap`); at these minima the g2o form gives chi2 within
/// ~0.01 % of them, and both forms reach the same poses to well under a millimetre.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ResidualForm {
    /// g2o's `t2v(E) = (x, y, yaw)` (`EdgeSE2`).
    #[default]
    G2o,
    /// GTSAM's `Pose2::Logmap(E)` (`BetweenFactor<Pose2>`): reproduces GTSAM's error exactly.
    Logmap,
}

/// How the poses are initialised before the nonlinear solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Initialisation {
    /// Start from the current poses (the file's vertices, odometry, or the last solution).
    #[default]
    Current,
    /// Chordal relaxation (Carlone et al., ICRA 2015) in SE(2): rotations from the joint linear
    /// relaxation over translations and rotations relaxed to R^2, refined by Gauss-Newton on
    /// the rotation-only problem, then translations by linear least squares with rotations
    /// fixed. Ignores the current poses (except the fixed node's). Reaches the best-known
    /// minima on graphs with large rotation noise (M3500a/b/c, MITb) where a local method
    /// started from odometry does not, and cuts iterations everywhere else.
    Chordal,
    /// Solve twice, from the current poses and from the chordal initialisation, and keep the
    /// solution with the lower final cost (robust cost with kernels, chi2 without). Neither
    /// start wins everywhere: from the file's poses LM stops at chi2 770.7 on MITb and 11135 on
    /// M3500b where chordal reaches 41.2 and 2054.7, while a good current estimate (an
    /// incremental SLAM graph) can beat a relaxation that ignores it. Costs both solves;
    /// [`OptimizationReport::initialisation`] says which one was kept.
    Best,
}

/// Levenberg-Marquardt damping parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmConfig {
    /// Initial damping `lambda` added to the diagonal of the normal equations. Default 1e-5
    /// (GTSAM's `lambdaInitial`).
    pub initial_lambda: f64,
    /// Largest damping before giving up. Default 1e10.
    pub max_lambda: f64,
    /// Smallest damping. Default 1e-12.
    pub min_lambda: f64,
    /// Marquardt's scaling: damp with `lambda diag(H)` instead of `lambda I`, which is
    /// invariant to the units of the information matrices. Default false.
    pub diagonal_damping: bool,
}

impl Default for LmConfig {
    fn default() -> Self {
        Self {
            initial_lambda: 1e-5,
            max_lambda: 1e10,
            min_lambda: 1e-12,
            diagonal_damping: false,
        }
    }
}

/// Configuration of [`crate::PoseGraph::optimise`]. The defaults match the GTSAM settings the
/// benchmark targets use (LM, 100 iterations, relative and absolute decrease 1e-5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OptimizerConfig {
    /// Gauss-Newton or Levenberg-Marquardt. Default LM.
    pub algorithm: Algorithm,
    /// Maximum number of iterations (linearisations). Default 100.
    pub max_iterations: usize,
    /// Stop when the cost decrease of an iteration is below this fraction of the cost.
    /// Default 1e-5.
    pub relative_tolerance: f64,
    /// Stop when the cost decrease of an iteration is below this (chi2 units). Default 1e-5.
    pub absolute_tolerance: f64,
    /// Stop when the largest step component is below this (metres / radians). Default 1e-10.
    pub step_tolerance: f64,
    /// Error map: g2o's `t2v` (default) or GTSAM's `Logmap`.
    pub residual: ResidualForm,
    /// Kernel on odometry edges. Default none.
    pub odometry_kernel: RobustKernel,
    /// Kernel on loop-closure edges. Default none.
    pub loop_closure_kernel: RobustKernel,
    /// Initialisation before the nonlinear solve. Default: the current poses.
    pub initialisation: Initialisation,
    /// Levenberg-Marquardt damping.
    pub lm: LmConfig,
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        Self {
            algorithm: Algorithm::LevenbergMarquardt,
            max_iterations: 100,
            relative_tolerance: 1e-5,
            absolute_tolerance: 1e-5,
            step_tolerance: 1e-10,
            residual: ResidualForm::G2o,
            odometry_kernel: RobustKernel::None,
            loop_closure_kernel: RobustKernel::None,
            initialisation: Initialisation::Current,
            lm: LmConfig::default(),
        }
    }
}

impl OptimizerConfig {
    /// Checks the tolerances and kernel parameters.
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |name: &str, v: f64| {
            Err(crate::PoseGraphError::InvalidArgument(format!(
                "{name} must be finite and >= 0, got {v}"
            )))
        };
        for (name, v) in [
            ("relative_tolerance", self.relative_tolerance),
            ("absolute_tolerance", self.absolute_tolerance),
            ("step_tolerance", self.step_tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, v);
            }
        }
        if !(self.lm.initial_lambda > 0.0 && self.lm.max_lambda >= self.lm.initial_lambda) {
            return Err(crate::PoseGraphError::InvalidArgument(format!(
                "bad LM damping {:?}",
                self.lm
            )));
        }
        self.odometry_kernel.validate()?;
        self.loop_closure_kernel.validate()
    }
}

/// Why the optimiser stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// The cost decrease fell below the relative or absolute tolerance.
    CostConverged,
    /// The step fell below the step tolerance.
    StepConverged,
    /// `max_iterations` reached.
    MaxIterations,
    /// Gauss-Newton increased the cost; the previous (better) state was kept.
    CostIncreased,
    /// Levenberg-Marquardt could not find a decreasing step before `max_lambda`.
    LambdaLimit,
    /// The graph has nothing to optimise (all nodes fixed).
    NothingToOptimise,
}

/// Outcome of one optimisation.
#[derive(Clone, Debug, PartialEq)]
pub struct OptimizationReport {
    /// `sum e^T Omega e` over all edges and priors before optimisation (after initialisation
    /// when [`Initialisation::Chordal`] is used: see `chi2_before_initialisation`).
    pub initial_chi2: f64,
    /// The same sum at the returned poses.
    pub final_chi2: f64,
    /// chi2 of the poses the call started from (before any initialisation).
    pub chi2_before_initialisation: f64,
    /// Robust cost `sum rho(s)` at the returned poses (equal to `final_chi2` without kernels).
    pub final_cost: f64,
    /// Iterations (linearisations + accepted or final step).
    pub iterations: usize,
    /// Numeric Cholesky factorisations (LM retries included).
    pub factorisations: usize,
    /// Why it stopped.
    pub stop_reason: StopReason,
    /// Wall time of the whole call (structure, initialisation, iterations).
    pub time: Duration,
    /// Part of `time` spent on ordering and symbolic analysis (zero when reused).
    pub symbolic_time: Duration,
    /// Whether the cached symbolic factorisation was reused unchanged.
    pub reused_symbolic: bool,
    /// Stored entries of the Cholesky factor.
    pub factor_nnz: usize,
    /// The initialisation the returned poses came from: [`Initialisation::Current`] or
    /// [`Initialisation::Chordal`] (with [`Initialisation::Best`], the one that won).
    pub initialisation: Initialisation,
}

impl OptimizationReport {
    /// True when it stopped on a tolerance (not on the iteration or damping limit).
    pub fn converged(&self) -> bool {
        matches!(
            self.stop_reason,
            StopReason::CostConverged | StopReason::StepConverged
        )
    }
}
