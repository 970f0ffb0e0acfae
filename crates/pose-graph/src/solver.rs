//! Sparse Gauss-Newton / Levenberg-Marquardt over SE(2): factor compilation, analytic
//! Jacobians, in-place assembly of the normal equations and the iteration loop.

use std::time::{Duration, Instant};

use nalgebra::{Matrix3, Vector3};

use crate::error::{PoseGraphError, Result};
use crate::graph::{EdgeKind, PoseGraph};
use crate::init;
use crate::kernel::RobustKernel;
use crate::optimizer::{
    Algorithm, Initialisation, OptimizationReport, OptimizerConfig, ResidualForm, StopReason,
};
use crate::se2::{logmap_coefficients, pose_from_vector, pose_to_vector, wrap_angle};
use crate::sparse::{BlockPattern, SparseCholesky};

/// Marks a node that is not a variable (fixed).
pub(crate) const FIXED: u32 = u32::MAX;

/// A pose as `[x, y, yaw]` (metres, metres, radians).
pub(crate) type State = [f64; 3];

/// One residual term: a between edge, or a prior (an edge from a fixed pose).
#[derive(Clone, Debug)]
pub(crate) struct Factor {
    /// Node `i` (ignored when `fixed_i` is set).
    pub i: usize,
    /// Node `j`.
    pub j: usize,
    /// Pose of `i` when it is not a node (priors).
    pub fixed_i: Option<State>,
    /// Measurement `(x, y, yaw)` and `cos`, `sin` of its yaw.
    pub z: State,
    pub cz: f64,
    pub sz: f64,
    /// Information (already multiplied by the edge weight).
    pub info: Matrix3<f64>,
    pub kernel: RobustKernel,
    /// Variable block of `i` and `j` (or [`FIXED`]).
    pub vi: u32,
    pub vj: u32,
    /// Slot of the off-diagonal block in the pattern (when both are variables).
    pub slot: u32,
}

/// Cached sparse structure, reused by later optimisations of the same (or grown) graph.
#[derive(Debug)]
pub(crate) struct SolverCache {
    pub pattern: BlockPattern,
    pub chol: SparseCholesky,
    pub fixed: Option<usize>,
    /// Blocks and factor size at the last full AMD ordering.
    pub amd_blocks: usize,
    pub amd_factor_nnz: usize,
}

/// The compiled problem: factors, variable map and sizes.
pub(crate) struct Problem {
    pub factors: Vec<Factor>,
    pub var_of: Vec<u32>,
    pub vars: usize,
    pub fixed: Option<usize>,
}

impl Problem {
    /// Compiles the active edges and priors of `graph` with the kernels of `config`.
    pub fn new(
        graph: &PoseGraph,
        odometry_kernel: RobustKernel,
        loop_kernel: RobustKernel,
    ) -> Self {
        let n = graph.poses.len();
        let fixed = graph.fixed_node().map(|f| f.0);
        let mut var_of = vec![FIXED; n];
        let mut vars = 0u32;
        for (k, v) in var_of.iter_mut().enumerate() {
            if Some(k) != fixed {
                *v = vars;
                vars += 1;
            }
        }
        let mut factors = Vec::with_capacity(graph.edges.len() + graph.priors.len());
        for (_, e) in graph.edges().filter(|(_, e)| e.weight > 0.0) {
            let z = pose_to_vector(&e.measurement);
            let kernel = match e.kind {
                EdgeKind::Odometry => odometry_kernel,
                EdgeKind::LoopClosure => loop_kernel,
            };
            factors.push(Factor {
                i: e.from.0,
                j: e.to.0,
                fixed_i: None,
                z: [z.x, z.y, z.z],
                cz: e.measurement.rotation.re,
                sz: e.measurement.rotation.im,
                info: e.information * e.weight,
                kernel,
                vi: var_of[e.from.0],
                vj: var_of[e.to.0],
                slot: 0,
            });
        }
        for p in &graph.priors {
            let zp = pose_to_vector(&p.pose);
            factors.push(Factor {
                i: p.node.0,
                j: p.node.0,
                fixed_i: Some([zp.x, zp.y, zp.z]),
                z: [0.0; 3],
                cz: 1.0,
                sz: 0.0,
                info: p.information,
                kernel: RobustKernel::None,
                vi: FIXED,
                vj: var_of[p.node.0],
                slot: 0,
            });
        }
        Self {
            factors,
            var_of,
            vars: vars as usize,
            fixed,
        }
    }

    /// The block couplings of the factors.
    pub fn pairs(&self) -> Vec<(u32, u32)> {
        self.factors
            .iter()
            .filter(|f| f.vi != FIXED && f.vj != FIXED)
            .map(|f| (f.vi, f.vj))
            .collect()
    }

    /// Records each factor's off-diagonal slot in `pattern`.
    pub fn assign_slots(&mut self, pattern: &BlockPattern) {
        for f in &mut self.factors {
            if f.vi != FIXED && f.vj != FIXED {
                f.slot = pattern.slot(f.vi.min(f.vj), f.vi.max(f.vj));
            }
        }
    }
}

/// The error `e` of factor `f` at `xi`, `xj`, and its Jacobians with respect to additive
/// perturbations of `(x, y, yaw)` of `i` and `j`.
#[inline]
pub(crate) fn evaluate(
    form: ResidualForm,
    f: &Factor,
    xi: &State,
    xj: &State,
    jac: bool,
) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let (si, ci) = xi[2].sin_cos();
    let dx = xj[0] - xi[0];
    let dy = xj[1] - xi[1];
    let qx = ci * dx + si * dy;
    let qy = -si * dx + ci * dy;
    let ux = qx - f.z[0];
    let uy = qy - f.z[1];
    let (cz, sz) = (f.cz, f.sz);
    let tex = cz * ux + sz * uy;
    let tey = -sz * ux + cz * uy;
    let th = wrap_angle(xj[2] - xi[2] - f.z[2]);
    let (mut e, mut ji, mut jj) = (
        Vector3::new(tex, tey, th),
        Matrix3::zeros(),
        Matrix3::zeros(),
    );
    if jac {
        // A = Rz^T Ri^T.
        let ca = cz * ci - sz * si;
        let sa = sz * ci + cz * si;
        let d0 = cz * qy - sz * qx;
        let d1 = -sz * qy - cz * qx;
        ji = Matrix3::new(-ca, -sa, d0, sa, -ca, d1, 0.0, 0.0, -1.0);
        jj = Matrix3::new(ca, sa, 0.0, -sa, ca, 0.0, 0.0, 0.0, 1.0);
    }
    if form == ResidualForm::Logmap {
        let (a, da) = logmap_coefficients(th);
        let h = 0.5 * th;
        e = Vector3::new(a * tex + h * tey, -h * tex + a * tey, th);
        if jac {
            let m = Matrix3::new(
                a,
                h,
                da * tex + 0.5 * tey,
                -h,
                a,
                -0.5 * tex + da * tey,
                0.0,
                0.0,
                1.0,
            );
            ji = m * ji;
            jj = m * jj;
        }
    }
    (e, ji, jj)
}

/// Robust cost and plain chi2 of all factors at `x`.
pub(crate) fn cost(problem: &Problem, x: &[State], form: ResidualForm) -> (f64, f64) {
    let mut cost = 0.0;
    let mut chi2 = 0.0;
    for f in &problem.factors {
        let xi = f.fixed_i.as_ref().unwrap_or(&x[f.i]);
        let (e, _, _) = evaluate(form, f, xi, &x[f.j], false);
        let s = e.dot(&(f.info * e));
        cost += f.kernel.evaluate(s).0;
        chi2 += s;
    }
    (cost, chi2)
}

/// chi2 of one factor at `x` (no kernel).
pub(crate) fn factor_chi2(f: &Factor, x: &[State], form: ResidualForm) -> f64 {
    let xi = f.fixed_i.as_ref().unwrap_or(&x[f.i]);
    let (e, _, _) = evaluate(form, f, xi, &x[f.j], false);
    e.dot(&(f.info * e))
}

#[inline]
fn add_diag(pattern: &BlockPattern, vals: &mut [f64], v: u32, m: &Matrix3<f64>) {
    for b in 0..3 {
        let base = pattern.diag_index(v, 0, b);
        for a in 0..=b {
            vals[base + a] += m[(a, b)];
        }
    }
}

#[inline]
fn add_offdiag(pattern: &BlockPattern, vals: &mut [f64], slot: u32, c: u32, m: &Matrix3<f64>) {
    for b in 0..3 {
        let base = pattern.offdiag_index(slot, c, 0, b);
        for a in 0..3 {
            vals[base + a] += m[(a, b)];
        }
    }
}

/// Assembles `H = sum J^T W J` (upper triangle, in place) and `b = sum J^T W e`; returns the
/// robust cost and chi2 at `x`.
pub(crate) fn linearize(
    problem: &Problem,
    x: &[State],
    form: ResidualForm,
    pattern: &BlockPattern,
    vals: &mut [f64],
    b: &mut [f64],
) -> (f64, f64) {
    vals.fill(0.0);
    b.fill(0.0);
    let mut cost = 0.0;
    let mut chi2 = 0.0;
    for f in &problem.factors {
        let xi = f.fixed_i.as_ref().unwrap_or(&x[f.i]);
        let (e, ji, jj) = evaluate(form, f, xi, &x[f.j], true);
        let oe = f.info * e;
        let s = e.dot(&oe);
        let (rho, w) = f.kernel.evaluate(s);
        cost += rho;
        chi2 += s;
        let wo = f.info * w;
        let jit_o = (f.vi != FIXED).then(|| ji.transpose() * wo);
        let jjt_o = (f.vj != FIXED).then(|| jj.transpose() * wo);
        if let Some(m) = &jit_o {
            add_diag(pattern, vals, f.vi, &(m * ji));
            let g = m * e;
            let o = f.vi as usize * 3;
            for k in 0..3 {
                b[o + k] += g[k];
            }
        }
        if let Some(m) = &jjt_o {
            add_diag(pattern, vals, f.vj, &(m * jj));
            let g = m * e;
            let o = f.vj as usize * 3;
            for k in 0..3 {
                b[o + k] += g[k];
            }
        }
        if let (Some(mi), Some(_)) = (&jit_o, &jjt_o) {
            let hij = mi * jj;
            if f.vi < f.vj {
                add_offdiag(pattern, vals, f.slot, f.vj, &hij);
            } else {
                add_offdiag(pattern, vals, f.slot, f.vi, &hij.transpose());
            }
        }
    }
    (cost, chi2)
}

/// After an iteration that lowered the cost by less than this fraction, the next one first
/// tries the previous factorisation with the new gradient.
const LAZY_STEP_FRACTION: f64 = 1e-3;

/// A chord step may end the optimisation only if the fresh step before it lowered the cost
/// by less than this fraction.
const LAZY_CONVERGED_FRACTION: f64 = 1e-4;

/// The gradient `b = sum J^T W e` at `x` (no Hessian); returns the robust cost.
pub(crate) fn gradient(problem: &Problem, x: &[State], form: ResidualForm, b: &mut [f64]) -> f64 {
    b.fill(0.0);
    let mut cost = 0.0;
    for f in &problem.factors {
        let xi = f.fixed_i.as_ref().unwrap_or(&x[f.i]);
        let (e, ji, jj) = evaluate(form, f, xi, &x[f.j], true);
        let oe = f.info * e;
        let (rho, w) = f.kernel.evaluate(e.dot(&oe));
        cost += rho;
        let woe = oe * w;
        for (v, j) in [(f.vi, &ji), (f.vj, &jj)] {
            if v != FIXED {
                let g = j.transpose() * woe;
                let o = v as usize * 3;
                for k in 0..3 {
                    b[o + k] += g[k];
                }
            }
        }
    }
    cost
}

/// `x (+) delta`: additive on `(x, y, yaw)` with the yaw wrapped.
pub(crate) fn retract(problem: &Problem, x: &[State], delta: &[f64], out: &mut Vec<State>) {
    out.clear();
    out.extend(x.iter().zip(&problem.var_of).map(|(s, &v)| {
        if v == FIXED {
            *s
        } else {
            let o = v as usize * 3;
            [
                s[0] + delta[o],
                s[1] + delta[o + 1],
                wrap_angle(s[2] + delta[o + 2]),
            ]
        }
    }));
}

/// Builds or reuses the sparse structure for `problem` and returns (cache, symbolic time,
/// reused unchanged).
pub(crate) fn prepare_structure(
    cache: Option<SolverCache>,
    problem: &mut Problem,
) -> Result<(SolverCache, Duration, bool)> {
    let t0 = Instant::now();
    let pattern = BlockPattern::new(3, problem.vars, &problem.pairs());
    problem.assign_slots(&pattern);
    if let Some(c) = cache {
        if c.pattern == pattern && c.fixed == problem.fixed {
            return Ok((c, Duration::ZERO, true));
        }
        // Grown graph with the same gauge: keep the old elimination order and append the new
        // blocks (cheap symbolic analysis, no reordering), unless the graph grew a lot or the
        // factor filled in too much.
        let old = c.chol.block_order.len();
        if c.fixed == problem.fixed
            && pattern.blocks >= old
            && (pattern.blocks - old) * 5 < c.amd_blocks
        {
            let mut order = c.chol.block_order.clone();
            order.extend(old..pattern.blocks);
            let chol = SparseCholesky::new(&pattern, order)?;
            let allowed =
                c.amd_factor_nnz as f64 * 1.3 * pattern.blocks as f64 / c.amd_blocks.max(1) as f64;
            if (chol.factor_nnz() as f64) <= allowed {
                let cache = SolverCache {
                    pattern,
                    chol,
                    fixed: problem.fixed,
                    ..c
                };
                return Ok((cache, t0.elapsed(), false));
            }
        }
    }
    let order = pattern.block_amd()?;
    let chol = SparseCholesky::new(&pattern, order)?;
    let amd_factor_nnz = chol.factor_nnz();
    let cache = SolverCache {
        amd_blocks: pattern.blocks,
        amd_factor_nnz,
        pattern,
        chol,
        fixed: problem.fixed,
    };
    Ok((cache, t0.elapsed(), false))
}

pub(crate) fn states_of(graph: &PoseGraph) -> Vec<State> {
    graph
        .poses
        .iter()
        .map(|p| {
            let v = pose_to_vector(p);
            [v.x, v.y, v.z]
        })
        .collect()
}

pub(crate) fn write_states(graph: &mut PoseGraph, x: &[State]) {
    for (p, s) in graph.poses.iter_mut().zip(x) {
        *p = pose_from_vector(&Vector3::new(s[0], s[1], s[2]));
    }
}

impl PoseGraph {
    /// Optimises all poses (except the fixed one) by sparse GN or LM, starting from the current
    /// poses (warm start) or from a chordal initialisation, and writes the result back.
    ///
    /// Errors: empty or disconnected graph, bad configuration, a factorisation that fails even
    /// with damping.
    pub fn optimise(&mut self, config: &OptimizerConfig) -> Result<OptimizationReport> {
        if config.initialisation == Initialisation::Best {
            return self.optimise_best_start(config);
        }
        let t0 = Instant::now();
        config.validate()?;
        self.check_connected()?;
        let mut problem = Problem::new(self, config.odometry_kernel, config.loop_closure_kernel);
        let mut x = states_of(self);
        let (_, chi2_before) = cost(&problem, &x, config.residual);
        if !chi2_before.is_finite() {
            return Err(PoseGraphError::NonFinite {
                what: "initial chi2".into(),
            });
        }
        let (mut cache, symbolic_time, reused) =
            prepare_structure(self.cache.take(), &mut problem)?;
        if config.initialisation == Initialisation::Chordal {
            init::chordal(self, &problem, &mut x)?;
        }
        let result = iterate(&problem, &mut cache, &mut x, config);
        let factor_nnz = cache.chol.factor_nnz();
        self.cache = Some(cache);
        let (iterations, factorisations, stop_reason, initial) = result?;
        write_states(self, &x);
        let (final_cost, final_chi2) = cost(&problem, &x, config.residual);
        Ok(OptimizationReport {
            initial_chi2: initial,
            final_chi2,
            chi2_before_initialisation: chi2_before,
            final_cost,
            iterations,
            factorisations,
            stop_reason,
            time: t0.elapsed(),
            symbolic_time,
            reused_symbolic: reused,
            factor_nnz,
            initialisation: config.initialisation,
        })
    }

    /// [`Initialisation::Best`]: solves a copy from the chordal initialisation and this graph
    /// from its current poses, and keeps the lower final cost (ties keep the current start).
    /// The report is the kept solve's, with `time` and `factorisations` of both.
    fn optimise_best_start(&mut self, config: &OptimizerConfig) -> Result<OptimizationReport> {
        let t0 = Instant::now();
        let with = |initialisation| OptimizerConfig {
            initialisation,
            ..*config
        };
        let mut chordal_graph = self.clone();
        let chordal = chordal_graph.optimise(&with(Initialisation::Chordal))?;
        let current = self.optimise(&with(Initialisation::Current))?;
        let factorisations = chordal.factorisations + current.factorisations;
        let mut kept = if chordal.final_cost < current.final_cost {
            // same structure: the cached symbolic analysis of this graph stays valid
            self.poses = chordal_graph.poses;
            chordal
        } else {
            current
        };
        kept.factorisations = factorisations;
        kept.time = t0.elapsed();
        Ok(kept)
    }

    /// chi2 (`sum e^T Omega e`, weights applied, no kernel) of the current poses.
    pub fn chi2(&self, form: ResidualForm) -> f64 {
        let problem = Problem::new(self, RobustKernel::None, RobustKernel::None);
        cost(&problem, &states_of(self), form).1
    }
}

/// The GN / LM loop. Returns (iterations, factorisations, stop reason, initial chi2).
fn iterate(
    problem: &Problem,
    cache: &mut SolverCache,
    x: &mut Vec<State>,
    config: &OptimizerConfig,
) -> Result<(usize, usize, StopReason, f64)> {
    let form = config.residual;
    let n = problem.vars * 3;
    if n == 0 {
        let chi2 = cost(problem, x, form).1;
        return Ok((0, 0, StopReason::NothingToOptimise, chi2));
    }
    let pattern = &cache.pattern;
    let diag_idx = pattern.diagonal_indices();
    let mut vals = vec![0.0; pattern.nnz()];
    let mut b = vec![0.0; n];
    let mut delta = vec![0.0; n];
    let mut diag = vec![0.0; n];
    let mut scale = vec![0.0; n];
    let marquardt = config.lm.diagonal_damping;
    let mut x_new = Vec::with_capacity(x.len());
    let lm = config.algorithm == Algorithm::LevenbergMarquardt;
    let mut lambda = if lm { config.lm.initial_lambda } else { 0.0 };
    let mut nu = 2.0;
    let (mut cost_now, initial_chi2) = linearize(problem, x, form, pattern, &mut vals, &mut b);
    let mut iterations = 0;
    let mut factorisations = 0;
    // False after a small step: `b` is the gradient at `x` but the factor is the previous one.
    let mut fresh_hessian = true;
    let mut last_fresh_decrease = f64::INFINITY;
    let stop = loop {
        if iterations >= config.max_iterations {
            break StopReason::MaxIterations;
        }
        iterations += 1;
        let mut lazy_cost = None;
        if !fresh_hessian {
            // Lazy step: the previous factorisation with the new gradient (a chord step; near
            // the minimum it is as good as a fresh Gauss-Newton step and skips the factorisation).
            for (dk, bk) in delta.iter_mut().zip(&b) {
                *dk = -bk;
            }
            cache.chol.solve_in_place(&mut delta, 1);
            retract(problem, x, &delta, &mut x_new);
            let trial = cost(problem, &x_new, form).0;
            if trial < cost_now {
                lazy_cost = Some(trial);
            } else {
                cost_now = linearize(problem, x, form, pattern, &mut vals, &mut b).0;
            }
            fresh_hessian = true;
        }
        if lazy_cost.is_none() {
            for (d, &k) in diag.iter_mut().zip(&diag_idx) {
                *d = vals[k];
            }
        }
        let new_cost = if let Some(c) = lazy_cost {
            c
        } else {
            loop {
                for ((d, s), &k) in diag.iter().zip(&mut scale).zip(&diag_idx) {
                    *s = if marquardt {
                        lambda * d.max(1e-9)
                    } else {
                        lambda
                    };
                    vals[k] = d + *s;
                }
                factorisations += 1;
                let ok = cache.chol.factor(pattern, &vals);
                if ok {
                    for (dk, bk) in delta.iter_mut().zip(&b) {
                        *dk = -bk;
                    }
                    cache.chol.solve_in_place(&mut delta, 1);
                    retract(problem, x, &delta, &mut x_new);
                }
                let trial = if ok {
                    cost(problem, &x_new, form).0
                } else {
                    f64::NAN
                };
                if !lm {
                    if !ok {
                        return Err(PoseGraphError::Factorisation(
                        "the normal equations are not positive definite (try Levenberg-Marquardt)"
                            .into(),
                    ));
                    }
                    break trial;
                }
                let predicted: f64 = 0.5
                    * delta
                        .iter()
                        .zip(&b)
                        .zip(&scale)
                        .map(|((d, g), s)| d * (s * d - g))
                        .sum::<f64>();
                let rho = (cost_now - trial) / predicted;
                if ok && trial < cost_now && rho > 0.0 {
                    let f = 1.0 - (2.0 * rho - 1.0).powi(3);
                    lambda = (lambda * f.max(1.0 / 3.0)).max(config.lm.min_lambda);
                    nu = 2.0;
                    break trial;
                }
                // No step changes the cost beyond the tolerances: converged (keep x).
                let tolerance = config
                    .absolute_tolerance
                    .max(config.relative_tolerance * cost_now);
                if ok && (cost_now - trial).abs() <= tolerance {
                    break f64::NEG_INFINITY;
                }
                lambda *= nu;
                nu *= 2.0;
                if lambda > config.lm.max_lambda {
                    break f64::NAN;
                }
            }
        };
        if new_cost == f64::NEG_INFINITY {
            break StopReason::CostConverged;
        }
        if new_cost.is_nan() {
            break StopReason::LambdaLimit;
        }
        if !lm && (new_cost > cost_now || new_cost.is_nan()) {
            break StopReason::CostIncreased;
        }
        let decrease = cost_now - new_cost;
        let old = cost_now;
        std::mem::swap(x, &mut x_new);
        let step = delta.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        if step < config.step_tolerance {
            break StopReason::StepConverged;
        }
        let small =
            decrease < config.absolute_tolerance || decrease < config.relative_tolerance * old;
        let was_lazy = lazy_cost.is_some();
        // A small decrease from a chord step only means convergence when the last fresh step
        // was already nearly converged; otherwise the stale factor may just be a poor model.
        if small && (!was_lazy || last_fresh_decrease < LAZY_CONVERGED_FRACTION) {
            break StopReason::CostConverged;
        }
        if !was_lazy {
            last_fresh_decrease = decrease / old.max(f64::MIN_POSITIVE);
        }
        if decrease < LAZY_STEP_FRACTION * old && !small {
            cost_now = gradient(problem, x, form, &mut b);
            fresh_hessian = false;
        } else {
            cost_now = linearize(problem, x, form, pattern, &mut vals, &mut b).0;
        }
    };
    Ok((iterations, factorisations, stop, initial_chi2))
}
