//! Rotation and Gaussian smoothing of a Cartesian radar image in one step, as three shears
//! (Paeth) whose 1-D resampling kernels are sampled Gaussians.
//!
//! Why not bilinear rotation after a blur: bilinear interpolation blurs by a different
//! amount at every sub-pixel phase, and not at all for the unrotated candidate. Blurring
//! removes more of the scan-to-scan speckle than of the common structure, so blurred
//! (rotated) candidates score a higher normalised correlation than the unrotated one, and
//! the yaw estimate is pushed away from zero: on a simulated 1.6 km stretch, +20 to +40 mdeg
//! per scan for true yaws of 0.1 to 0.5 deg and the mirror image for left turns. A sampled
//! Gaussian of at least ~0.7 px sums to the same filter at every phase (its Poisson ripple is
//! `exp(-2 pi^2 sigma^2)` ~ 1e-4), so every candidate, the unrotated one included, is smoothed
//! by the same isotropic Gaussian and none is favoured.

use crate::disk::Disk;

/// Narrowest per-pass kernel, pixels: below this the sampled Gaussian's response depends on
/// the sub-pixel phase again.
const MIN_PASS_SIGMA_PX: f64 = 0.6;

/// Rotates `w x w` images about their centre pixel while smoothing them with an isotropic
/// Gaussian, for yaws well inside +-90 deg (the shears grow as `tan(yaw / 2)`).
#[derive(Debug, Clone)]
pub(crate) struct SmoothRotation {
    disk: Disk,
    /// Padding on each side of the working images, pixels (sheared content and kernel
    /// tails stay inside).
    pad: usize,
    /// Kernel standard deviations of the two row passes and the column pass, pixels.
    sigma_rows: f64,
    sigma_cols: f64,
}

/// Per-thread working images of a [`SmoothRotation`].
#[derive(Debug, Clone)]
pub(crate) struct ShearScratch {
    a: Vec<f32>,
    b: Vec<f32>,
    /// One row's kernel.
    weights: Vec<f32>,
    /// The column pass's kernels, tap-major (`taps x side`), and each column's first row
    /// offset.
    column_weights: Vec<f32>,
    column_offsets: Vec<i64>,
    /// Runs of columns `j0..j1` with the same row offset.
    runs: Vec<(usize, usize, i64)>,
}

impl SmoothRotation {
    /// Rotation of `w x w` images smoothed by a Gaussian of `sigma_px` pixels (raised to
    /// `MIN_PASS_SIGMA_PX * sqrt(2)` ~ 0.85 px when smaller).
    pub(crate) fn new(w: usize, sigma_px: f64) -> Self {
        // the two row passes share the row variance; the column pass takes it alone
        let sigma_rows = (sigma_px / std::f64::consts::SQRT_2).max(MIN_PASS_SIGMA_PX);
        let sigma_cols = sigma_rows * std::f64::consts::SQRT_2;
        let taps = half_taps(sigma_cols);
        Self {
            disk: Disk::new(w),
            // shearing the disk grows it by < 2 % for |yaw| <= 30 deg
            pad: 2 * taps + 2 + w / 50,
            sigma_rows,
            sigma_cols,
        }
    }

    /// Side of the images rotated, pixels.
    pub(crate) fn width(&self) -> usize {
        self.disk.width()
    }

    /// Working images for one thread.
    pub(crate) fn scratch(&self) -> ShearScratch {
        let side = self.disk.width() + 2 * self.pad;
        ShearScratch {
            a: vec![0.0; side * side],
            b: vec![0.0; side * side],
            weights: Vec::new(),
            column_weights: Vec::new(),
            column_offsets: Vec::new(),
            runs: Vec::new(),
        }
    }

    /// Writes `src` (`w x w`, row-major, SDK layout) smoothed and rotated by yaw `theta`
    /// (radians, positive = right turn) into the disk of the top-left `w x w` of `dst`
    /// (`n x n`, the pixels outside the disk untouched, to be zero): `dst(q) =
    /// (G * src)(R(theta)^T q)` in the sensor frame (x up, y right), `src` taken as zero
    /// outside its disk. Returns the sum of squares written.
    pub(crate) fn rotate_into(
        &self,
        src: &[f32],
        theta: f64,
        scratch: &mut ShearScratch,
        dst: &mut [f32],
        n: usize,
    ) -> f64 {
        let w = self.disk.width();
        let (pad, side) = (self.pad, w + 2 * self.pad);
        let centre = (w / 2 + pad) as f64;
        // R(theta)^T = Y(b) X(a) Y(b): Y(b) (x, y) = (x, y + b x), X(a) (x, y) = (x + a y, y);
        // x = centre - row, y = column - centre
        let b = -(theta / 2.0).tan();
        let a = theta.sin();
        let ShearScratch {
            a: img,
            b: tmp,
            weights,
            column_weights,
            column_offsets,
            runs,
        } = scratch;

        // pass 1, rows: out(r, j) = in(r, j + b x_r), from the disk of src
        img.fill(0.0);
        for i in 0..w {
            let (lo, hi) = self.disk.span(i);
            if lo > hi {
                continue;
            }
            let r = i + pad;
            let shift = b * (centre - r as f64) - pad as f64;
            resample_row(
                &src[i * w..(i + 1) * w],
                (lo, hi),
                shift,
                self.sigma_rows,
                weights,
                &mut img[r * side..(r + 1) * side],
                (0, side - 1),
            );
        }
        // pass 2, columns: out(r, j) = in(r - a y_j, j); kernels per column, applied a row
        // at a time so that the inner loops run along memory
        let taps = column_kernels(
            side,
            |j| -a * (j as f64 - centre),
            self.sigma_cols,
            column_weights,
            column_offsets,
        );
        runs.clear();
        let mut j0 = 0;
        while j0 < side {
            // a run of columns reading the same rows
            let off = column_offsets[j0];
            let j1 = (j0..side)
                .find(|&j| column_offsets[j] != off)
                .unwrap_or(side);
            runs.push((j0, j1, off));
            j0 = j1;
        }
        // only what pass 3 reads: the rows of the output disk, its spans widened by the shift
        // and the kernel
        let k3 = half_taps(self.sigma_rows) as i64;
        for i in 0..w {
            let (lo, hi) = self.disk.span(i);
            if lo > hi {
                continue;
            }
            let r = i + pad;
            let s0 = (b * (centre - r as f64) + pad as f64).floor() as i64;
            let c0 = (lo as i64 + s0 - k3).clamp(0, side as i64) as usize;
            let c1 = (hi as i64 + s0 + k3 + 2).clamp(0, side as i64) as usize;
            let out = &mut tmp[r * side..(r + 1) * side];
            out[c0..c1].fill(0.0);
            for &(j0, j1, off) in runs.iter() {
                let (j0, j1) = (j0.max(c0), j1.min(c1));
                if j0 >= j1 {
                    continue;
                }
                for t in 0..taps {
                    let row = r as i64 + off + t as i64;
                    if row < 0 || row >= side as i64 {
                        continue;
                    }
                    let row = row as usize;
                    let input = &img[row * side + j0..row * side + j1];
                    let wt = &column_weights[t * side + j0..t * side + j1];
                    for ((o, &v), &g) in out[j0..j1].iter_mut().zip(input).zip(wt) {
                        *o += g * v;
                    }
                }
            }
        }
        // pass 3, rows again, straight into the output disk
        let mut energy = 0.0f64;
        for i in 0..w {
            let (lo, hi) = self.disk.span(i);
            if lo > hi {
                continue;
            }
            let r = i + pad;
            let shift = b * (centre - r as f64) + pad as f64;
            let out = &mut dst[i * n..i * n + w];
            resample_row(
                &tmp[r * side..(r + 1) * side],
                (0, side - 1),
                shift,
                self.sigma_rows,
                weights,
                out,
                (lo, hi),
            );
            energy += sum_of_squares(&out[lo..=hi]);
        }
        energy
    }
}

/// Sum of squares in eight independent lanes (a single running sum is a serial chain).
fn sum_of_squares(values: &[f32]) -> f64 {
    let mut lanes = [0.0f32; 8];
    let chunks = values.chunks_exact(8);
    let rest: f32 = chunks.remainder().iter().map(|v| v * v).sum();
    for c in chunks {
        for (l, v) in lanes.iter_mut().zip(c) {
            *l += v * v;
        }
    }
    (lanes.iter().sum::<f32>() + rest) as f64
}

/// Fills `weights` with the normalised Gaussian of `sigma` pixels sampled for the sub-pixel
/// phase `f` in `[0, 1)`: tap `t` (of `2k + 2`) weighs the input `t - k` pixels from
/// `floor(position)`. Two exps (the recurrence `g(d + 1) = g(d) exp(-(2 d + 1) / (2
/// sigma^2))`). Returns `k`.
fn gaussian_taps(sigma: f64, f: f64, weights: &mut Vec<f32>) -> i64 {
    let k = half_taps(sigma) as i64;
    let inv = 1.0 / (2.0 * sigma * sigma);
    weights.clear();
    let d = -(k as f64) - f;
    let mut g = (-(d * d) * inv).exp();
    let step = (-2.0 * inv).exp();
    let mut ratio = (-(2.0 * d + 1.0) * inv).exp();
    for _ in 0..2 * k + 2 {
        weights.push(g as f32);
        g *= ratio;
        ratio *= step;
    }
    let total: f32 = weights.iter().sum();
    weights.iter_mut().for_each(|v| *v /= total);
    k
}

/// Per-column kernels of a column pass that reads column `j` at row `r + shift(j)`: tap-major
/// weights (`taps x side`) and each column's first row offset; returns the tap count.
fn column_kernels(
    side: usize,
    shift: impl Fn(usize) -> f64,
    sigma: f64,
    weights: &mut Vec<f32>,
    offsets: &mut Vec<i64>,
) -> usize {
    let taps = 2 * half_taps(sigma) + 2;
    weights.clear();
    weights.resize(taps * side, 0.0);
    offsets.clear();
    let mut one = Vec::with_capacity(taps);
    for j in 0..side {
        let s = shift(j);
        let s0 = s.floor();
        let k = gaussian_taps(sigma, s - s0, &mut one);
        offsets.push(s0 as i64 - k);
        for (t, &g) in one.iter().enumerate() {
            weights[t * side + j] = g;
        }
    }
    taps
}

/// The empty span.
const EMPTY: (usize, usize) = (usize::MAX, 0);

/// Kernel half width for `sigma`, pixels (3 sigma).
fn half_taps(sigma: f64) -> usize {
    (2.5 * sigma).ceil() as usize
}

/// `out[j] = sum_m g(j + shift - m) input[m]` for `j` in `want` (inclusive; the rest of
/// `out` untouched), `g` the Gaussian of `sigma` pixels normalised at this sub-pixel phase,
/// `input` zero outside `valid` (inclusive). Writes zero where no tap reaches `valid` and
/// returns the span of `want` that may be non-zero (`EMPTY` when none).
fn resample_row(
    input: &[f32],
    valid: (usize, usize),
    shift: f64,
    sigma: f64,
    weights: &mut Vec<f32>,
    out: &mut [f32],
    want: (usize, usize),
) -> (usize, usize) {
    let s0 = shift.floor();
    let k = gaussian_taps(sigma, shift - s0, weights);
    let taps = weights.len() as i64;
    let off = s0 as i64 - k;
    let (vlo, vhi) = (valid.0 as i64, valid.1 as i64);
    // outputs touched by some tap, and those whose taps all lie inside `valid`
    let lo = (vlo - off - taps + 1).max(want.0 as i64);
    let hi = (vhi - off).min(want.1 as i64);
    out[want.0..=want.1].fill(0.0);
    if lo > hi {
        return EMPTY;
    }
    let (ilo, ihi) = ((vlo - off).max(lo), (vhi - off - taps + 1).min(hi));
    let edge = |j: i64, out: &mut [f32]| {
        let mut acc = 0.0f32;
        for (t, &wt) in weights.iter().enumerate() {
            let m = j + off + t as i64;
            if m >= vlo && m <= vhi {
                acc += wt * input[m as usize];
            }
        }
        out[j as usize] = acc;
    };
    if ilo > ihi {
        (lo..=hi).for_each(|j| edge(j, out));
    } else {
        (lo..ilo).for_each(|j| edge(j, out));
        interior(input, weights, off, ilo as usize, ihi as usize, out);
        (ihi + 1..=hi).for_each(|j| edge(j, out));
    }
    (lo as usize, hi as usize)
}

/// `out[j] = sum_t weights[t] input[j + off + t]` for `j` in `lo..=hi`, every tap in bounds;
/// eight outputs at a time so that the compiler keeps them in vector registers.
fn interior(input: &[f32], weights: &[f32], off: i64, lo: usize, hi: usize, out: &mut [f32]) {
    const L: usize = 8;
    let base = (lo as i64 + off) as usize;
    let count = hi + 1 - lo;
    let mut j = 0;
    while j + L <= count {
        let mut acc = [0.0f32; L];
        for (t, &wt) in weights.iter().enumerate() {
            let s = &input[base + j + t..base + j + t + L];
            for l in 0..L {
                acc[l] += wt * s[l];
            }
        }
        out[lo + j..lo + j + L].copy_from_slice(&acc);
        j += L;
    }
    for jj in j..count {
        let s = &input[base + jj..base + jj + weights.len()];
        out[lo + jj] = weights.iter().zip(s).map(|(w, v)| w * v).sum();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(w: usize, seed: u64) -> Vec<f32> {
        let mut s = seed;
        (0..w * w)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 40) as f32 / (1u64 << 24) as f32
            })
            .collect()
    }

    fn centroid(img: &[f32], n: usize) -> (f64, f64, f64) {
        let (mut m, mut si, mut sj) = (0.0, 0.0, 0.0);
        for (k, &v) in img.iter().enumerate() {
            let v = v as f64;
            m += v;
            si += v * (k / n) as f64;
            sj += v * (k % n) as f64;
        }
        (si / m, sj / m, m)
    }

    #[test]
    fn a_forward_point_moves_right_for_a_right_turn() {
        // a point 40 px ahead of the sensor rotated by +10 deg lands at
        // (x, y) = 40 (cos 10, sin 10): 6.9 px to the right
        let (w, n) = (101, 128);
        let c = w / 2;
        let mut src = vec![0.0f32; w * w];
        src[(c - 40) * w + c] = 1.0;
        let rot = SmoothRotation::new(w, 1.0);
        let mut dst = vec![0.0f32; n * n];
        rot.rotate_into(&src, 10f64.to_radians(), &mut rot.scratch(), &mut dst, n);
        let (ci, cj, mass) = centroid(&dst, n);
        let (x, y) = (c as f64 - ci, cj - c as f64);
        let t = 10f64.to_radians();
        assert!((x - 40.0 * t.cos()).abs() < 0.02 && (y - 40.0 * t.sin()).abs() < 0.02);
        assert!((mass - 1.0).abs() < 1e-4, "mass {mass}");
    }

    #[test]
    fn zero_rotation_is_an_isotropic_gaussian_blur() {
        let (w, n) = (61, 64);
        let c = w / 2;
        let mut src = vec![0.0f32; w * w];
        src[c * w + c] = 1.0;
        let rot = SmoothRotation::new(w, 1.5);
        let mut dst = vec![0.0f32; n * n];
        rot.rotate_into(&src, 0.0, &mut rot.scratch(), &mut dst, n);
        let (mut vi, mut vj) = (0.0, 0.0);
        for (k, &v) in dst.iter().enumerate() {
            let (di, dj) = ((k / n) as f64 - c as f64, (k % n) as f64 - c as f64);
            vi += v as f64 * di * di;
            vj += v as f64 * dj * dj;
        }
        // sigma 1.5 px, truncated at 2.5 sigma: variance 2.25 less ~1 %, the same both ways
        assert!(
            (vi / 2.25 - 1.0).abs() < 0.02 && (vj / 2.25 - 1.0).abs() < 0.02,
            "{vi} {vj}"
        );
        assert!((vi / vj - 1.0).abs() < 0.01, "{vi} {vj}");
    }

    #[test]
    fn smoothing_is_the_same_at_every_sub_pixel_phase() {
        // the energy of rotated speckle must not single out the unrotated candidate (with
        // bilinear interpolation it drops by a fifth at 0.5 deg); here within 0.04 %
        let (w, n) = (251, 256);
        let src = noise(w, 7);
        let rot = SmoothRotation::new(w, 1.0);
        let mut scratch = rot.scratch();
        let mut dst = vec![0.0f32; n * n];
        let e0 = rot.rotate_into(&src, 0.0, &mut scratch, &mut dst, n);
        for deg in [0.05, 0.1, 0.25, 0.5, 1.0, 3.0, 15.0] {
            let e = rot.rotate_into(&src, f64::to_radians(deg), &mut scratch, &mut dst, n);
            assert!((e / e0 - 1.0).abs() < 0.002, "{deg} deg: {:.4}", e / e0);
        }
    }
}
