//! The correlation volume `C[theta, x, y]` and its softmax (soft-argmax) statistics.
//!
//! Values are normalised cross-correlations, `C = sum(S1 * S2_theta(. - t)) /
//! sqrt(E1 * E2_theta)` with `E` the zero-lag energies (sum of squares) of the two masked
//! images: dimensionless, in `[0, 1]` for non-negative images, and independent of the pixel
//! size and of the power scale. The softmax `w ~ exp(beta * C)` over a grid is a Riemann sum
//! of the continuous density `exp(beta * C(t, theta))`, so one temperature `beta` means the
//! same at 0.2, 0.4 or 0.8 m/px.

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

/// Correlation volume over the whole translation grid for a set of candidate rotations.
///
/// Plane `k` belongs to yaw `thetas()[k]`; within a plane, FFT index `(u, v)` is the
/// translation `x = -d(u) * res`, `y = d(v) * res` with `d(u) = u` for `u < n/2`, else
/// `u - n` (metres, sensor frame of the earlier scan). Planes that a fast match skipped are
/// marked not evaluated and hold stale data.
#[derive(Debug, Clone)]
pub struct CorrelationVolume {
    n: usize,
    resolution_m: f64,
    thetas: Vec<f64>,
    data: Vec<f32>,
    evaluated: Vec<bool>,
    plane_max: Vec<f32>,
}

/// Softmax-weighted moments of the candidate poses `(x, y, yaw)` for one temperature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftmaxMoments {
    /// Sum of the (max-subtracted) weights; at least 1 when any plane was evaluated.
    pub weight_sum: f64,
    /// Weighted mean `(x, y, yaw)`, metres and radians: the soft-argmax.
    pub mean: Vector3<f64>,
    /// Weighted second moment `E[p p^T]` (not centred).
    pub second_moment: Matrix3<f64>,
}

impl SoftmaxMoments {
    /// The weighted second moment about `centre`: `E[(p - c)(p - c)^T]`; with `centre` the
    /// mean this is the covariance.
    pub fn spread_about(&self, centre: &Vector3<f64>) -> Matrix3<f64> {
        let m = &self.mean;
        let s = self.second_moment - centre * m.transpose() - m * centre.transpose()
            + centre * centre.transpose();
        (s + s.transpose()) * 0.5
    }
}

impl CorrelationVolume {
    pub(crate) fn new(n: usize, resolution_m: f64, thetas: Vec<f64>) -> Self {
        let k = thetas.len();
        Self {
            n,
            resolution_m,
            data: vec![0.0; k * n * n],
            evaluated: vec![false; k],
            plane_max: vec![f32::NEG_INFINITY; k],
            thetas,
        }
    }

    /// Side of each translation plane (FFT size), pixels.
    pub fn plane_size(&self) -> usize {
        self.n
    }

    /// Translation grid spacing, metres.
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }

    /// Candidate yaw of each plane, radians (positive = right turn).
    pub fn thetas(&self) -> &[f64] {
        &self.thetas
    }

    /// Whether plane `k` was computed by the last match.
    pub fn is_evaluated(&self, k: usize) -> bool {
        self.evaluated.get(k).copied().unwrap_or(false)
    }

    /// Number of planes computed by the last match.
    pub fn evaluated_count(&self) -> usize {
        self.evaluated.iter().filter(|&&e| e).count()
    }

    /// Plane `k` (row-major `n x n` normalised correlations), when evaluated.
    pub fn plane(&self, k: usize) -> Option<&[f32]> {
        let nn = self.n * self.n;
        self.is_evaluated(k)
            .then(|| &self.data[k * nn..(k + 1) * nn])
    }

    /// Largest correlation of plane `k` (`-inf` when not evaluated).
    pub fn plane_max(&self, k: usize) -> f32 {
        if self.is_evaluated(k) {
            self.plane_max[k]
        } else {
            f32::NEG_INFINITY
        }
    }

    /// Largest correlation over the evaluated planes and the plane holding it.
    pub fn max(&self) -> Option<(f32, usize)> {
        (0..self.thetas.len())
            .filter(|&k| self.evaluated[k])
            .map(|k| (self.plane_max[k], k))
            .max_by(|a, b| a.0.total_cmp(&b.0))
    }

    /// The volume's peak refined to sub-cell precision: the best cell, moved along each axis
    /// to the vertex of the parabola through it and its two neighbours (yaw: through the
    /// neighbouring planes' maxima, when evaluated; offsets clamped to half a cell).
    /// Returns `(x, y, yaw)`, metres and radians.
    pub fn refined_peak(&self) -> Option<Vector3<f64>> {
        let (_, k) = self.max()?;
        let n = self.n;
        let nn = n * n;
        let plane = &self.data[k * nn..(k + 1) * nn];
        let (best, _) = plane.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
        let (u, v) = (best / n, best % n);
        let vertex = |m: f32, c: f32, p: f32| -> f64 {
            let (m, c, p) = (m as f64, c as f64, p as f64);
            let den = m - 2.0 * c + p;
            if den < 0.0 {
                (0.5 * (m - p) / den).clamp(-0.5, 0.5)
            } else {
                0.0
            }
        };
        let at = |uu: usize, vv: usize| plane[(uu % n) * n + vv % n];
        let c0 = plane[best];
        let du = vertex(at(u + n - 1, v), c0, at(u + 1, v));
        let dv = vertex(at(u, v + n - 1), c0, at(u, v + 1));
        let dk =
            if k > 0 && k + 1 < self.thetas.len() && self.evaluated[k - 1] && self.evaluated[k + 1]
            {
                vertex(self.plane_max[k - 1], c0, self.plane_max[k + 1])
            } else {
                0.0
            };
        let (x, y) = self.translation_of(u, v);
        let step = if self.thetas.len() > 1 {
            self.thetas[1] - self.thetas[0]
        } else {
            0.0
        };
        Some(Vector3::new(
            x - du * self.resolution_m,
            y + dv * self.resolution_m,
            self.thetas[k] + dk * step,
        ))
    }

    /// Translation `(x, y)` in metres of FFT index `(u, v)`.
    pub fn translation_of(&self, u: usize, v: usize) -> (f64, f64) {
        let d = |a: usize| {
            if a < self.n / 2 {
                a as f64
            } else {
                a as f64 - self.n as f64
            }
        };
        (-d(u) * self.resolution_m, d(v) * self.resolution_m)
    }

    pub(crate) fn begin(&mut self) {
        self.evaluated.fill(false);
    }

    /// Mutable planes with their indices and max slots, for the matcher to fill.
    pub(crate) fn planes_mut(
        &mut self,
    ) -> impl IndexedParallelIterator<Item = (usize, (&mut [f32], &mut f32))> {
        let nn = self.n * self.n;
        self.data
            .par_chunks_mut(nn)
            .zip(self.plane_max.par_iter_mut())
            .enumerate()
    }

    pub(crate) fn mark_evaluated(&mut self, k: usize) {
        self.evaluated[k] = true;
    }

    /// Softmax moments of `exp(beta * (C - max))` over the evaluated planes.
    ///
    /// With `gate = Some(g)` cells with `beta * (C - max) < -g` are skipped (their weight is
    /// below `exp(-g)`); `None` sums every cell (the exact reference). Returns `None` when no
    /// plane was evaluated.
    pub fn softmax_moments(&self, beta: f64, gate: Option<f64>) -> Option<SoftmaxMoments> {
        let (gmax, _) = self.max()?;
        let gmax = gmax as f64;
        let n = self.n;
        let nn = n * n;
        let res = self.resolution_m;
        let threshold = gate.map(|g| (gmax - g / beta.max(f64::MIN_POSITIVE)) as f32);
        let d = |a: usize| -> f64 {
            if a < n / 2 {
                a as f64
            } else {
                a as f64 - n as f64
            }
        };
        // per plane: w, w x, w y, w th, w x^2, w x y, w x th, w y^2, w y th, w th^2
        let sums = (0..self.thetas.len())
            .into_par_iter()
            .filter(|&k| self.evaluated[k])
            .map(|k| {
                let plane = &self.data[k * nn..(k + 1) * nn];
                let th = self.thetas[k];
                let mut acc = [0.0f64; 6];
                if let Some(t) = threshold {
                    if self.plane_max[k] < t {
                        return [0.0; 10];
                    }
                }
                for (u, row) in plane.chunks_exact(n).enumerate() {
                    let x = -d(u) * res;
                    let (mut sw, mut swy, mut swyy) = (0.0f64, 0.0f64, 0.0f64);
                    for (v, &c) in row.iter().enumerate() {
                        if let Some(t) = threshold {
                            if c < t {
                                continue;
                            }
                        }
                        let w = (beta * (c as f64 - gmax)).exp();
                        let y = d(v) * res;
                        sw += w;
                        swy += w * y;
                        swyy += w * y * y;
                    }
                    acc[0] += sw;
                    acc[1] += sw * x;
                    acc[2] += swy;
                    acc[3] += sw * x * x;
                    acc[4] += swy * x;
                    acc[5] += swyy;
                }
                [
                    acc[0],
                    acc[1],
                    acc[2],
                    th * acc[0],
                    acc[3],
                    acc[4],
                    th * acc[1],
                    acc[5],
                    th * acc[2],
                    th * th * acc[0],
                ]
            })
            .reduce(
                || [0.0; 10],
                |mut a, b| {
                    for (x, y) in a.iter_mut().zip(b) {
                        *x += y;
                    }
                    a
                },
            );
        let total = sums[0];
        let m1 = Vector3::new(sums[1], sums[2], sums[3]);
        let mut m2 = Matrix3::zeros();
        m2[(0, 0)] = sums[4];
        m2[(0, 1)] = sums[5];
        m2[(0, 2)] = sums[6];
        m2[(1, 1)] = sums[7];
        m2[(1, 2)] = sums[8];
        m2[(2, 2)] = sums[9];
        if !(total > 0.0 && total.is_finite()) {
            return None;
        }
        m2[(1, 0)] = m2[(0, 1)];
        m2[(2, 0)] = m2[(0, 2)];
        m2[(2, 1)] = m2[(1, 2)];
        Some(SoftmaxMoments {
            weight_sum: total,
            mean: m1 / total,
            second_moment: m2 / total,
        })
    }

    /// The cells whose weight at temperature `beta_min` is above `exp(-tail)` relative to the
    /// peak, as `(C, x, y, yaw)`: enough to recompute the softmax for any `beta >= beta_min`
    /// (used by covariance calibration without keeping whole volumes).
    pub fn significant_cells(&self, beta_min: f64, tail: f64) -> Vec<Cell> {
        let Some((gmax, _)) = self.max() else {
            return Vec::new();
        };
        let t = gmax - (tail / beta_min.max(f64::MIN_POSITIVE)) as f32;
        let n = self.n;
        let nn = n * n;
        let mut out = Vec::new();
        for k in 0..self.thetas.len() {
            if !self.evaluated[k] || self.plane_max[k] < t {
                continue;
            }
            for (i, &c) in self.data[k * nn..(k + 1) * nn].iter().enumerate() {
                if c >= t {
                    let (x, y) = self.translation_of(i / n, i % n);
                    out.push(Cell {
                        ncc: c,
                        pose: Vector3::new(x, y, self.thetas[k]),
                    });
                }
            }
        }
        out
    }
}

/// One candidate of the volume: its correlation and pose `(x, y, yaw)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    /// Normalised correlation.
    pub ncc: f32,
    /// Candidate `(x, y, yaw)`, metres and radians.
    pub pose: Vector3<f64>,
}

/// Softmax moments of a set of [`Cell`]s at temperature `beta` (max-subtracted).
pub fn cell_moments(cells: &[Cell], beta: f64) -> Option<SoftmaxMoments> {
    let gmax = cells.iter().map(|c| c.ncc).max_by(|a, b| a.total_cmp(b))? as f64;
    let mut total = 0.0;
    let mut m1 = Vector3::zeros();
    let mut m2 = Matrix3::zeros();
    for c in cells {
        let w = (beta * (c.ncc as f64 - gmax)).exp();
        total += w;
        m1 += w * c.pose;
        m2 += w * c.pose * c.pose.transpose();
    }
    (total > 0.0).then(|| SoftmaxMoments {
        weight_sum: total,
        mean: m1 / total,
        second_moment: m2 / total,
    })
}
