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
    pub(crate) plane_max: Vec<f32>,
    plane_argmax: Vec<u32>,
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
            plane_argmax: vec![0; k],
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

    /// `(x, y, yaw)` of the volume's maximum cell, metres and radians (`None` when no plane
    /// is evaluated).
    pub fn max_pose(&self) -> Option<Vector3<f64>> {
        let (_, k) = self.max()?;
        let i = self.plane_argmax[k] as usize;
        let (x, y) = self.translation_of(i / self.n, i % self.n);
        Some(Vector3::new(x, y, self.thetas[k]))
    }

    /// `(x, y, yaw)` of the strongest cell inside `window` that is the volume's maximum
    /// within `radius_m` and `window.radius_rad` of it (in every evaluated plane), i.e. a
    /// peak of its own and not a ripple on the flank of one outside the window; `None` when
    /// the window holds none.
    pub fn peak_within(&self, window: &VolumeWindow, radius_m: f64) -> Option<Vector3<f64>> {
        let n = self.n;
        let nn = n * n;
        let r = (radius_m / self.resolution_m).floor() as i64;
        let r2 = (radius_m / self.resolution_m).powi(2);
        let disk: Vec<(i64, i64)> = (-r..=r)
            .flat_map(|a| (-r..=r).map(move |b| (a, b)))
            .filter(|&(a, b)| ((a * a + b * b) as f64) <= r2)
            .collect();
        let at = |k: usize, u: i64, v: i64| {
            self.data
                [k * nn + (u.rem_euclid(n as i64) * n as i64 + v.rem_euclid(n as i64)) as usize]
        };
        let mut best: Option<(f32, Vector3<f64>)> = None;
        let planes = |yaw: f64| {
            (0..self.thetas.len()).filter(move |&k| {
                self.evaluated[k] && (self.thetas[k] - yaw).abs() <= window.radius_rad
            })
        };
        for k in planes(window.centre.z) {
            for (i, &c) in self.data[k * nn..(k + 1) * nn].iter().enumerate() {
                if best.is_some_and(|(b, _)| c <= b) {
                    continue;
                }
                let (u, v) = (i / n, i % n);
                let (x, y) = self.translation_of(u, v);
                let pose = Vector3::new(x, y, self.thetas[k]);
                if !window.contains(&pose) {
                    continue;
                }
                let (u, v) = (u as i64, v as i64);
                let local =
                    planes(pose.z).all(|q| disk.iter().all(|&(a, b)| at(q, u + a, v + b) <= c));
                if local {
                    best = Some((c, pose));
                }
            }
        }
        best.map(|(_, p)| p)
    }

    /// The volume's peak refined to sub-cell precision, `(x, y, yaw)` in metres and radians.
    ///
    /// Yaw: the vertex of the parabola through the best plane's maximum and its neighbours'
    /// (the profile over translation). Translation: in each of those planes, the vertex of
    /// the 2D quadratic (with cross term) through the 3 x 3 cells about its maximum, then
    /// interpolated quadratically to the refined yaw. Offsets are clamped to half a cell.
    pub fn refined_peak(&self) -> Option<Vector3<f64>> {
        let (_, k) = self.max()?;
        let kk = self.thetas.len();
        let has = |j: usize| j < kk && self.evaluated[j];
        let step = if kk > 1 {
            self.thetas[1] - self.thetas[0]
        } else {
            0.0
        };
        let (t0, c0) = self.plane_vertex(k);
        let (dk, t) = if k > 0 && has(k - 1) && has(k + 1) {
            let (tm, cm) = self.plane_vertex(k - 1);
            let (tp, cp) = self.plane_vertex(k + 1);
            let dk = parabola_vertex(cm as f32, c0 as f32, cp as f32);
            // linear between the best plane and the neighbour on the side of the vertex
            let t1 = if dk > 0.0 { tp } else { tm };
            (dk, t0 + (t1 - t0) * dk.abs())
        } else {
            (0.0, t0)
        };
        Some(Vector3::new(t.x, t.y, self.thetas[k] + dk * step))
    }

    /// Sub-cell translation `(x, y)` of plane `k`'s maximum (2D quadratic through the 3 x 3
    /// cells about it; the vertex is used when the fit is a proper maximum).
    fn plane_vertex(&self, k: usize) -> (nalgebra::Vector2<f64>, f64) {
        let n = self.n;
        let nn = n * n;
        let plane = &self.data[k * nn..(k + 1) * nn];
        let best = self.plane_argmax[k] as usize;
        let (u, v) = (best / n, best % n);
        let at = |du: i64, dv: i64| -> f64 {
            let uu = (u as i64 + du).rem_euclid(n as i64) as usize;
            let vv = (v as i64 + dv).rem_euclid(n as i64) as usize;
            plane[uu * n + vv] as f64
        };
        let c = at(0, 0);
        let gu = 0.5 * (at(1, 0) - at(-1, 0));
        let gv = 0.5 * (at(0, 1) - at(0, -1));
        let huu = at(1, 0) - 2.0 * c + at(-1, 0);
        let hvv = at(0, 1) - 2.0 * c + at(0, -1);
        let huv = 0.25 * (at(1, 1) - at(1, -1) - at(-1, 1) + at(-1, -1));
        let det = huu * hvv - huv * huv;
        let (du, dv) = if huu < 0.0 && det > 0.0 {
            // vertex: -H^-1 g
            (
                (-(hvv * gu - huv * gv) / det).clamp(-0.5, 0.5),
                (-(-huv * gu + huu * gv) / det).clamp(-0.5, 0.5),
            )
        } else {
            (
                parabola_vertex(at(-1, 0) as f32, c as f32, at(1, 0) as f32),
                parabola_vertex(at(0, -1) as f32, c as f32, at(0, 1) as f32),
            )
        };
        let (x, y) = self.translation_of(u, v);
        let peak = c + 0.5 * (gu * du + gv * dv);
        (
            nalgebra::Vector2::new(x - du * self.resolution_m, y + dv * self.resolution_m),
            peak,
        )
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
    ) -> impl IndexedParallelIterator<Item = (usize, (&mut [f32], (&mut f32, &mut u32)))> {
        let nn = self.n * self.n;
        self.data
            .par_chunks_mut(nn)
            .zip(
                self.plane_max
                    .par_iter_mut()
                    .zip(self.plane_argmax.par_iter_mut()),
            )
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
        self.softmax_moments_within(beta, gate, None)
    }

    /// [`Self::softmax_moments`] over the cells of `window` only (all cells with `None`);
    /// `max` is then the largest correlation inside the window. `None` when no evaluated
    /// cell is inside it.
    pub fn softmax_moments_within(
        &self,
        beta: f64,
        gate: Option<f64>,
        window: Option<&VolumeWindow>,
    ) -> Option<SoftmaxMoments> {
        let n = self.n;
        let nn = n * n;
        let res = self.resolution_m;
        let d = |a: usize| -> f64 {
            if a < n / 2 {
                a as f64
            } else {
                a as f64 - n as f64
            }
        };
        let in_plane = |k: usize| {
            self.evaluated[k]
                && window.is_none_or(|w| (self.thetas[k] - w.centre.z).abs() <= w.radius_rad)
        };
        // the window's rows and, per row, its half-width in y
        let row_half = |x: f64| -> Option<f64> {
            match window {
                None => Some(f64::INFINITY),
                Some(w) => {
                    let dx = x - w.centre.x;
                    let r2 = w.radius_m * w.radius_m - dx * dx;
                    (r2 >= 0.0).then(|| r2.sqrt())
                }
            }
        };
        let inside_y = |y: f64, half: f64| window.is_none_or(|w| (y - w.centre.y).abs() <= half);
        let gmax = match window {
            None => self.max()?.0 as f64,
            Some(_) => {
                let mut m = f32::NEG_INFINITY;
                for k in (0..self.thetas.len()).filter(|&k| in_plane(k)) {
                    let plane = &self.data[k * nn..(k + 1) * nn];
                    for (u, row) in plane.chunks_exact(n).enumerate() {
                        let Some(half) = row_half(-d(u) * res) else {
                            continue;
                        };
                        for (v, &c) in row.iter().enumerate() {
                            if c > m && inside_y(d(v) * res, half) {
                                m = c;
                            }
                        }
                    }
                }
                if !m.is_finite() {
                    return None;
                }
                m as f64
            }
        };
        let threshold = gate.map(|g| (gmax - g / beta.max(f64::MIN_POSITIVE)) as f32);
        // per plane: w, w x, w y, w th, w x^2, w x y, w x th, w y^2, w y th, w th^2
        let sums = (0..self.thetas.len())
            .into_par_iter()
            .filter(|&k| in_plane(k))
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
                    let Some(half) = row_half(x) else {
                        continue;
                    };
                    let (mut sw, mut swy, mut swyy) = (0.0f64, 0.0f64, 0.0f64);
                    for (v, &c) in row.iter().enumerate() {
                        if let Some(t) = threshold {
                            if c < t {
                                continue;
                            }
                        }
                        let y = d(v) * res;
                        if !inside_y(y, half) {
                            continue;
                        }
                        let w = (beta * (c as f64 - gmax)).exp();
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
            // Collected in plane order and summed sequentially: a parallel reduce would
            // associate the f64 sums differently from run to run (non-deterministic bits).
            .collect::<Vec<[f64; 10]>>()
            .into_iter()
            .fold([0.0; 10], |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x += y;
                }
                a
            });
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

    /// Per evaluated plane, its maximum and the largest cell farther than `separation_px`
    /// cells from it (a second mode), as `(C, x, y, yaw)`.
    pub fn plane_peaks(&self, separation_px: f64) -> Vec<crate::mode::Mode> {
        let n = self.n;
        let nn = n * n;
        let s2 = separation_px * separation_px;
        let wrap = |a: i64| {
            let a = a.rem_euclid(n as i64);
            if a > n as i64 / 2 {
                a - n as i64
            } else {
                a
            }
        };
        let mut out = Vec::new();
        for k in (0..self.thetas.len()).filter(|&k| self.evaluated[k]) {
            let plane = &self.data[k * nn..(k + 1) * nn];
            let best = self.plane_argmax[k] as usize;
            let (bu, bv) = ((best / n) as i64, (best % n) as i64);
            let (mut second, mut at) = (f32::NEG_INFINITY, None);
            for (i, &c) in plane.iter().enumerate() {
                if c <= second {
                    continue;
                }
                let (u, v) = (i as i64 / n as i64, i as i64 % n as i64);
                let (du, dv) = (wrap(u - bu), wrap(v - bv));
                if ((du * du + dv * dv) as f64) < s2 {
                    continue;
                }
                // a local maximum, not the flank of the first peak
                let at_cell = |a: i64, b: i64| {
                    plane[(a.rem_euclid(n as i64) * n as i64 + b.rem_euclid(n as i64)) as usize]
                };
                let local = [
                    (-1, -1),
                    (-1, 0),
                    (-1, 1),
                    (0, -1),
                    (0, 1),
                    (1, -1),
                    (1, 0),
                    (1, 1),
                ]
                .iter()
                .all(|&(a, b)| at_cell(u + a, v + b) <= c);
                if local {
                    second = c;
                    at = Some(i);
                }
            }
            for (c, i) in std::iter::once((self.plane_max[k], Some(best))).chain([(second, at)]) {
                if let Some(i) = i {
                    let (x, y) = self.translation_of(i / n, i % n);
                    out.push(crate::mode::Mode {
                        ncc: c,
                        pose: Vector3::new(x, y, self.thetas[k]),
                    });
                }
            }
        }
        out
    }

    /// The cells whose weight at temperature `beta_min` is above `exp(-tail)` relative to the
    /// peak, as `(C, x, y, yaw)`, at most `max_cells` of them (the strongest): enough to
    /// recompute the softmax for any `beta >= beta_min` (used by covariance calibration
    /// without keeping whole volumes). The result holds only what it returns: a low
    /// `beta_min` may pass millions of cells, so they are selected as compact
    /// `(C, index)` pairs and only the kept ones become [`Cell`]s.
    pub fn significant_cells(&self, beta_min: f64, tail: f64, max_cells: usize) -> Vec<Cell> {
        let Some((gmax, _)) = self.max().filter(|_| max_cells > 0) else {
            return Vec::new();
        };
        let t = gmax - (tail / beta_min.max(f64::MIN_POSITIVE)) as f32;
        let nn = self.n * self.n;
        let mut passed: Vec<(f32, usize)> = Vec::new();
        for k in 0..self.thetas.len() {
            if !self.evaluated[k] || self.plane_max[k] < t {
                continue;
            }
            let plane = &self.data[k * nn..(k + 1) * nn];
            passed.extend(
                plane
                    .iter()
                    .enumerate()
                    .filter(|&(_, &c)| c >= t)
                    .map(|(i, &c)| (c, k * nn + i)),
            );
        }
        if passed.len() > max_cells {
            passed.select_nth_unstable_by(max_cells - 1, |a, b| b.0.total_cmp(&a.0));
            passed.truncate(max_cells);
        }
        passed
            .into_iter()
            .map(|(ncc, index)| {
                let (k, i) = (index / nn, index % nn);
                let (x, y) = self.translation_of(i / self.n, i % self.n);
                Cell {
                    ncc,
                    pose: Vector3::new(x, y, self.thetas[k]),
                }
            })
            .collect()
    }
}

/// A neighbourhood of one pose in the volume: the cells within `radius_m` of
/// `centre`'s translation and `radius_rad` of its yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VolumeWindow {
    /// `(x, y, yaw)`, metres and radians.
    pub centre: Vector3<f64>,
    /// Translation radius, metres.
    pub radius_m: f64,
    /// Yaw half-width, radians.
    pub radius_rad: f64,
}

impl VolumeWindow {
    /// Whether `pose` `(x, y, yaw)` lies inside the window (the test
    /// [`CorrelationVolume::softmax_moments_within`] applies to cells).
    pub fn contains(&self, pose: &Vector3<f64>) -> bool {
        (pose.x - self.centre.x).hypot(pose.y - self.centre.y) <= self.radius_m
            && (pose.z - self.centre.z).abs() <= self.radius_rad
    }
}

/// Offset in `[-0.5, 0.5]` cells of the vertex of the parabola through `(-1, m)`, `(0, c)`,
/// `(1, p)`; 0 when the parabola is not a maximum.
fn parabola_vertex(m: f32, c: f32, p: f32) -> f64 {
    let (m, c, p) = (m as f64, c as f64, p as f64);
    let den = m - 2.0 * c + p;
    if den < 0.0 {
        (0.5 * (m - p) / den).clamp(-0.5, 0.5)
    } else {
        0.0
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3-plane volume on an 8x8 grid with `C = -(distance to (4, 4) in cells) - |k - 1|`.
    fn cone() -> CorrelationVolume {
        let n = 8;
        let mut v = CorrelationVolume::new(n, 0.5, vec![-0.01, 0.0, 0.01]);
        v.begin();
        let planes: Vec<usize> = v
            .planes_mut()
            .map(|(k, (plane, (max, argmax)))| {
                for (i, c) in plane.iter_mut().enumerate() {
                    let (u, w) = ((i / n) as f32 - 4.0, (i % n) as f32 - 4.0);
                    *c = -(u * u + w * w).sqrt() - (k as f32 - 1.0).abs();
                }
                *max = plane.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
                *argmax = (4 * n + 4) as u32;
                k
            })
            .collect();
        for k in planes {
            v.mark_evaluated(k);
        }
        v
    }

    #[test]
    fn significant_cells_are_the_strongest_within_the_tail_and_no_more() {
        let v = cone();
        // tail 1.5 at beta 1: C >= -1.5 -> the peak, its 4 + 4 diagonal neighbours in the
        // middle plane (-1, -1.41) and the two other planes' peaks (-1)
        let all = v.significant_cells(1.0, 1.5, usize::MAX);
        assert_eq!(all.len(), 11, "{all:?}");
        assert!(all.iter().all(|c| c.ncc >= -1.5));
        // capped: the strongest first (peak 0, then six at -1)
        let capped = v.significant_cells(1.0, 1.5, 3);
        assert_eq!(capped.len(), 3);
        assert_eq!(
            capped.capacity(),
            3,
            "a capped frame must not keep the gathering buffer"
        );
        let mut nccs: Vec<f32> = capped.iter().map(|c| c.ncc).collect();
        nccs.sort_by(f32::total_cmp);
        assert_eq!(nccs, vec![-1.0, -1.0, 0.0]);
        let peak = capped.iter().find(|c| c.ncc == 0.0).unwrap();
        let (x, y) = v.translation_of(4, 4);
        assert_eq!(peak.pose, Vector3::new(x, y, 0.0));
        assert!(v.significant_cells(1.0, 1.5, 0).is_empty());
    }
}
