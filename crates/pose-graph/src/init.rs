//! Chordal initialisation (Carlone, Tron, Daniilidis, Dellaert, ICRA 2015, "Initialization
//! techniques for 3D SLAM", here in SE(2)):
//!
//! 1. a joint linear relaxation over translations and rotations relaxed to R^2
//!    (`z = (cos, sin)`), in which the translation measurements also constrain the rotations;
//! 2. Gauss-Newton on the rotation-only problem from there (wrapped yaw residuals);
//! 3. translations by linear least squares with the rotations fixed (full translation
//!    information).
//!
//! Measured: from this start LM reaches chi2 912.1 / 2054.7 / 2554.7 on M3500a/b/c and 41.16
//! on MITb, where LM from the files' vertices stops far higher (the rotation-only chordal
//! relaxation alone gets M3500c only to 3840).

use nalgebra::{Matrix2, Matrix4, SMatrix, SVector, Vector2, Vector4};

use crate::error::{PoseGraphError, Result};
use crate::graph::PoseGraph;
use crate::solver::{Problem, State, FIXED};
use crate::sparse::{BlockPattern, SparseCholesky};

/// A linear residual `r = J_i u_i + J_j u_j + r0` over `D`-vectors, weighted by `w`.
struct LinearTerm<const D: usize> {
    vi: u32,
    vj: u32,
    ji: SMatrix<f64, D, D>,
    jj: SMatrix<f64, D, D>,
    r0: SVector<f64, D>,
    w: SMatrix<f64, D, D>,
}

type Linear2 = LinearTerm<2>;

/// Solves `min sum r^T W r` over `D`-vectors per variable block.
fn solve_linear<const D: usize>(
    vars: usize,
    terms: &[LinearTerm<D>],
) -> Result<Vec<SVector<f64, D>>> {
    let pairs: Vec<(u32, u32)> = terms
        .iter()
        .filter(|t| t.vi != FIXED && t.vj != FIXED)
        .map(|t| (t.vi, t.vj))
        .collect();
    let pattern = BlockPattern::new(D, vars, &pairs);
    let mut vals = vec![0.0; pattern.nnz()];
    let mut rhs = vec![0.0; vars * D];
    let add_diag = |vals: &mut [f64], v: u32, m: &SMatrix<f64, D, D>| {
        for b in 0..D {
            for a in 0..=b {
                vals[pattern.diag_index(v, a, b)] += m[(a, b)];
            }
        }
    };
    let mut add_rhs = |v: u32, g: &SVector<f64, D>| {
        for k in 0..D {
            rhs[v as usize * D + k] -= g[k];
        }
    };
    for t in terms {
        if t.vi != FIXED {
            let m = t.ji.transpose() * t.w;
            add_diag(&mut vals, t.vi, &(m * t.ji));
            add_rhs(t.vi, &(m * t.r0));
        }
        if t.vj != FIXED {
            let m = t.jj.transpose() * t.w;
            add_diag(&mut vals, t.vj, &(m * t.jj));
            add_rhs(t.vj, &(m * t.r0));
        }
        if t.vi != FIXED && t.vj != FIXED {
            let hij = t.ji.transpose() * t.w * t.jj;
            let (r, c, m) = if t.vi < t.vj {
                (t.vi, t.vj, hij)
            } else {
                (t.vj, t.vi, hij.transpose())
            };
            let slot = pattern.slot(r, c);
            for b in 0..D {
                for a in 0..D {
                    vals[pattern.offdiag_index(slot, c, a, b)] += m[(a, b)];
                }
            }
        }
    }
    let order = pattern.block_amd()?;
    let mut chol = SparseCholesky::new(&pattern, order)?;
    if !chol.factor(&pattern, &vals) {
        return Err(PoseGraphError::Factorisation(
            "chordal initialisation: singular system".into(),
        ));
    }
    chol.solve_in_place(&mut rhs, 1);
    Ok(rhs
        .chunks_exact(D)
        .map(SVector::<f64, D>::from_column_slice)
        .collect())
}

/// Joint SE(2) chordal relaxation: unknowns `(t, z)` per node with `z = (cos, sin)` relaxed
/// to R^2, residuals `t_j - t_i - R(z_i) t_ij` (world frame, isotropic weight = smallest
/// eigenvalue of the translation information) and `z_j - R(theta_ij) z_i` (weight = yaw
/// information). Linear because `R(z_i) t_ij` is linear in `z_i`; the translations inform
/// the rotations, which matters when the rotation measurements are very noisy.
fn chordal_se2_rotations(problem: &Problem, x: &mut [State]) -> Result<()> {
    let mut terms = Vec::with_capacity(problem.factors.len());
    for f in &problem.factors {
        let xi = f.fixed_i.unwrap_or(x[f.i]);
        let xj = x[f.j];
        let rz = rot(f.cz, f.sz);
        let (tx, ty) = (f.z[0], f.z[1]);
        // R(z) t = [[tx, -ty], [ty, tx]] z.
        let m = Matrix2::new(tx, -ty, ty, tx);
        let mut ji = Matrix4::zeros();
        ji.fixed_view_mut::<2, 2>(0, 0)
            .copy_from(&-Matrix2::identity());
        ji.fixed_view_mut::<2, 2>(0, 2).copy_from(&-m);
        ji.fixed_view_mut::<2, 2>(2, 2).copy_from(&-rz);
        let jj = Matrix4::identity();
        let tau = f
            .info
            .fixed_view::<2, 2>(0, 0)
            .into_owned()
            .symmetric_eigenvalues()
            .min()
            .max(1e-12);
        let kappa = f.info[(2, 2)].max(1e-12);
        let w = Matrix4::from_diagonal(&Vector4::new(tau, tau, kappa, kappa));
        let ui = Vector4::new(xi[0], xi[1], xi[2].cos(), xi[2].sin());
        let uj = Vector4::new(xj[0], xj[1], xj[2].cos(), xj[2].sin());
        let mut r0 = Vector4::zeros();
        if f.vi == FIXED {
            r0 += ji * ui;
        }
        if f.vj == FIXED {
            r0 += uj;
        }
        terms.push(LinearTerm::<4> {
            vi: f.vi,
            vj: f.vj,
            ji,
            jj,
            r0,
            w,
        });
    }
    let u = solve_linear(problem.vars, &terms)?;
    for (s, &v) in x.iter_mut().zip(&problem.var_of) {
        if v != FIXED {
            let uv = u[v as usize];
            s[2] = uv[3].atan2(uv[2]);
        }
    }
    Ok(())
}

/// Gauss-Newton iterations on the rotation-only problem after the chordal relaxation.
const ROTATION_REFINEMENT_ITERATIONS: usize = 10;

/// Refines the yaws by Gauss-Newton on `sum w (wrap(theta_j - theta_i - theta_ij))^2` (the
/// maximum-likelihood rotation synchronisation the chordal relaxation approximates).
/// Each yaw is the first component of a 2-vector block; the second is a dummy pinned to 0.
fn refine_rotations(problem: &Problem, x: &mut [State], iterations: usize) -> Result<()> {
    let e1 = Matrix2::new(1.0, 0.0, 0.0, 0.0);
    let e2 = Matrix2::new(0.0, 0.0, 0.0, 1.0);
    for _ in 0..iterations {
        let mut terms = Vec::with_capacity(problem.factors.len() + problem.vars);
        for f in &problem.factors {
            let ti = f.fixed_i.map_or(x[f.i][2], |p| p[2]);
            let r = crate::se2::wrap_angle(x[f.j][2] - ti - f.z[2]);
            let w = e1 * f.info[(2, 2)].max(1e-12);
            terms.push(Linear2 {
                vi: f.vi,
                vj: f.vj,
                ji: -e1,
                jj: e1,
                r0: Vector2::new(r, 0.0),
                w,
            });
        }
        for v in 0..problem.vars as u32 {
            terms.push(Linear2 {
                vi: FIXED,
                vj: v,
                ji: Matrix2::zeros(),
                jj: e2,
                r0: Vector2::zeros(),
                w: e2,
            });
        }
        let d = solve_linear(problem.vars, &terms)?;
        let mut largest = 0.0f64;
        for (s, &v) in x.iter_mut().zip(&problem.var_of) {
            if v != FIXED {
                let step = d[v as usize].x;
                largest = largest.max(step.abs());
                s[2] = crate::se2::wrap_angle(s[2] + step);
            }
        }
        if largest < 1e-9 {
            break;
        }
    }
    Ok(())
}

fn rot(c: f64, s: f64) -> Matrix2<f64> {
    Matrix2::new(c, -s, s, c)
}

/// Replaces `x` by the chordal initialisation of `problem` (the fixed node keeps its pose).
pub(crate) fn chordal(_graph: &PoseGraph, problem: &Problem, x: &mut [State]) -> Result<()> {
    // 1. Rotations from the joint SE(2) chordal relaxation, 2. refined on the rotation-only
    // problem, 3. translations by linear least squares with the rotations fixed.
    chordal_se2_rotations(problem, x)?;
    refine_rotations(problem, x, ROTATION_REFINEMENT_ITERATIONS)?;
    let mut terms = Vec::with_capacity(problem.factors.len());
    // r = A (t_j - t_i) - Rz^T t_z with A = Rz^T Ri^T, weighted by the translation block.
    for f in &problem.factors {
        let xi = f.fixed_i.unwrap_or(x[f.i]);
        let (si, ci) = xi[2].sin_cos();
        let a = rot(f.cz, f.sz).transpose() * rot(ci, si).transpose();
        let w = f.info.fixed_view::<2, 2>(0, 0).into_owned();
        let mut r0 = -(rot(f.cz, f.sz).transpose() * Vector2::new(f.z[0], f.z[1]));
        if f.vi == FIXED {
            r0 -= a * Vector2::new(xi[0], xi[1]);
        }
        if f.vj == FIXED {
            r0 += a * Vector2::new(x[f.j][0], x[f.j][1]);
        }
        terms.push(Linear2 {
            vi: f.vi,
            vj: f.vj,
            ji: -a,
            jj: a,
            r0,
            w,
        });
    }
    let t = solve_linear(problem.vars, &terms)?;
    for (s, &v) in x.iter_mut().zip(&problem.var_of) {
        if v != FIXED {
            s[0] = t[v as usize].x;
            s[1] = t[v as usize].y;
        }
    }
    Ok(())
}
