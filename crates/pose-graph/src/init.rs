//! Chordal initialisation: rotations by linear least squares over relaxed unit complex
//! numbers, then translations by linear least squares with the rotations fixed
//! (Carlone, Tron, Daniilidis, Dellaert, ICRA 2015, "Initialization techniques for 3D SLAM";
//! in 2D the chordal relaxation is the same linear problem as LAGO's without the phase
//! unwrapping).

use nalgebra::{Matrix2, Vector2};

use crate::error::{PoseGraphError, Result};
use crate::graph::PoseGraph;
use crate::solver::{Problem, State, FIXED};
use crate::sparse::{BlockPattern, SparseCholesky};

/// A linear residual `r = J_i u_i + J_j u_j + r0` over 2-vectors, weighted by `w`.
struct Linear2 {
    vi: u32,
    vj: u32,
    ji: Matrix2<f64>,
    jj: Matrix2<f64>,
    r0: Vector2<f64>,
    w: Matrix2<f64>,
}

/// Solves `min sum r^T W r` over 2-vectors per variable block.
fn solve_linear(vars: usize, terms: &[Linear2]) -> Result<Vec<Vector2<f64>>> {
    let pairs: Vec<(u32, u32)> = terms
        .iter()
        .filter(|t| t.vi != FIXED && t.vj != FIXED)
        .map(|t| (t.vi, t.vj))
        .collect();
    let pattern = BlockPattern::new(2, vars, &pairs);
    let mut vals = vec![0.0; pattern.nnz()];
    let mut rhs = vec![0.0; vars * 2];
    let add_diag = |vals: &mut [f64], v: u32, m: &Matrix2<f64>| {
        for b in 0..2 {
            for a in 0..=b {
                vals[pattern.diag_index(v, a, b)] += m[(a, b)];
            }
        }
    };
    for t in terms {
        if t.vi != FIXED {
            let m = t.ji.transpose() * t.w;
            add_diag(&mut vals, t.vi, &(m * t.ji));
            let g = m * t.r0;
            rhs[t.vi as usize * 2] -= g.x;
            rhs[t.vi as usize * 2 + 1] -= g.y;
        }
        if t.vj != FIXED {
            let m = t.jj.transpose() * t.w;
            add_diag(&mut vals, t.vj, &(m * t.jj));
            let g = m * t.r0;
            rhs[t.vj as usize * 2] -= g.x;
            rhs[t.vj as usize * 2 + 1] -= g.y;
        }
        if t.vi != FIXED && t.vj != FIXED {
            let hij = t.ji.transpose() * t.w * t.jj;
            let (r, c, m) = if t.vi < t.vj {
                (t.vi, t.vj, hij)
            } else {
                (t.vj, t.vi, hij.transpose())
            };
            let slot = pattern.slot(r, c);
            for b in 0..2 {
                for a in 0..2 {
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
        .chunks_exact(2)
        .map(|c| Vector2::new(c[0], c[1]))
        .collect())
}

fn rot(c: f64, s: f64) -> Matrix2<f64> {
    Matrix2::new(c, -s, s, c)
}

/// Replaces `x` by the chordal initialisation of `problem` (the fixed node keeps its pose).
pub(crate) fn chordal(_graph: &PoseGraph, problem: &Problem, x: &mut [State]) -> Result<()> {
    // 1. Rotations: r = z_j - R(theta_z) z_i, weight = yaw information.
    let mut terms = Vec::with_capacity(problem.factors.len());
    for f in &problem.factors {
        let rz = rot(f.cz, f.sz);
        let w = Matrix2::identity() * f.info[(2, 2)].max(1e-12);
        let xi = f.fixed_i.unwrap_or(x[f.i]);
        let zi = Vector2::new(xi[2].cos(), xi[2].sin());
        let zj = Vector2::new(x[f.j][2].cos(), x[f.j][2].sin());
        let mut r0 = Vector2::zeros();
        if f.vi == FIXED {
            r0 -= rz * zi;
        }
        if f.vj == FIXED {
            r0 += zj;
        }
        terms.push(Linear2 {
            vi: f.vi,
            vj: f.vj,
            ji: -rz,
            jj: Matrix2::identity(),
            r0,
            w,
        });
    }
    let z = solve_linear(problem.vars, &terms)?;
    for (s, &v) in x.iter_mut().zip(&problem.var_of) {
        if v != FIXED {
            let zv = z[v as usize];
            s[2] = zv.y.atan2(zv.x);
        }
    }
    // 2. Translations with rotations fixed: r = A (t_j - t_i) - Rz^T t_z, A = Rz^T Ri^T.
    terms.clear();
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
