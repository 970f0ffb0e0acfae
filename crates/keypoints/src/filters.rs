//! Image filters used by the classical front end: separable Gaussian blur (exact kernel for
//! small sigma, three box passes for large sigma), gradient magnitude and bilinear sampling.
//!
//! Images are `ndarray::Array2<f32>` in row-major (row, column) order; sigmas are in pixels.
//! Outside the image counts as zero (radar images are zero beyond the data).

use ndarray::Array2;

/// Sigma (pixels) from which the blur uses three box passes instead of an exact kernel.
const BOX_SIGMA_PX: f32 = 1.5;

/// Gaussian blur of `img` with standard deviation `sigma_px` (pixels); `sigma_px <= 0`
/// returns a copy.
///
/// Both axes run as column passes (vectorisable row-vector arithmetic) with a transpose in
/// between (see [`blur_transposed`]).
pub fn gaussian_blur(img: &Array2<f32>, sigma_px: f32) -> Array2<f32> {
    if sigma_px <= 0.0 {
        return img.clone();
    }
    let (h, w) = img.dim();
    let src = img.as_standard_layout();
    let (mut t, mut out, mut scratch) = (Vec::new(), Vec::new(), Vec::new());
    blur_transposed(
        src.as_slice().expect("standard layout"),
        h,
        w,
        sigma_px,
        &mut t,
        &mut scratch,
    );
    // blur(x)^T blurred again would blur twice: transpose back instead.
    out.resize(h * w, 0.0);
    transpose(&t, &mut out, w, h);
    Array2::from_shape_vec((h, w), out).expect("shape")
}

/// The Gaussian blur of the row-major `rows x cols` image `src`, written transposed
/// (`cols x rows`) into `out`: a column pass, one transpose, a column pass.
///
/// Because the blur is isotropic, `blur_transposed(x^T)` is `blur(x)` in the normal layout,
/// so a pipeline that keeps one transposed copy of its input needs one transpose per blur.
/// `out` and `scratch` are resized as needed and reused (no allocation once they are big
/// enough); `sigma_px <= 0` only transposes.
pub fn blur_transposed(
    src: &[f32],
    rows: usize,
    cols: usize,
    sigma_px: f32,
    out: &mut Vec<f32>,
    scratch: &mut Vec<f32>,
) {
    let n = rows * cols;
    let src = &src[..n];
    if out.len() != n {
        out.resize(n, 0.0);
    }
    // `scratch` holds the transposed intermediate image and a strip buffer for the middle
    // box pass.
    let need = n + rows.max(cols) * STRIP;
    if scratch.len() != need {
        scratch.resize(need, 0.0);
    }
    let (transposed, strip) = scratch.split_at_mut(n);
    if sigma_px <= 0.0 {
        transpose(src, out, rows, cols);
        return;
    }
    if sigma_px < BOX_SIGMA_PX {
        let kernel = gaussian_kernel(sigma_px);
        convolve_cols(src, out, rows, cols, &kernel);
        transpose(out, transposed, rows, cols);
        convolve_cols(transposed, out, cols, rows, &kernel);
    } else {
        // Three boxes of width 2r+1 have variance 3 ((2r+1)^2 - 1) / 12.
        let r = (((4.0 * sigma_px * sigma_px + 1.0).sqrt() - 1.0) / 2.0).round() as usize;
        let r = r.max(1);
        box3_cols(src, out, strip, rows, cols, r);
        transpose(out, transposed, rows, cols);
        box3_cols(transposed, out, strip, cols, rows, r);
    }
}

/// Transposes a row-major `h x w` image into `dst` (`w x h`), in cache-friendly blocks.
pub fn transpose(src: &[f32], dst: &mut [f32], h: usize, w: usize) {
    const BLOCK: usize = 16;
    let (src, dst) = (&src[..h * w], &mut dst[..h * w]);
    for i0 in (0..h).step_by(BLOCK) {
        let i1 = (i0 + BLOCK).min(h);
        for j0 in (0..w).step_by(BLOCK) {
            let j1 = (j0 + BLOCK).min(w);
            for i in i0..i1 {
                let row = &src[i * w + j0..i * w + j1];
                for (jj, &v) in row.iter().enumerate() {
                    dst[(j0 + jj) * h + i] = v;
                }
            }
        }
    }
}

/// Normalised 1-D Gaussian kernel truncated at 3 sigma.
fn gaussian_kernel(sigma: f32) -> Vec<f32> {
    let radius = (3.0 * sigma).ceil().max(1.0) as i32;
    let mut k: Vec<f32> = (-radius..=radius)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    k
}

fn convolve_cols(src: &[f32], dst: &mut [f32], h: usize, w: usize, k: &[f32]) {
    let r = k.len() / 2;
    for i in 0..h {
        let out = &mut dst[i * w..(i + 1) * w];
        out.iter_mut().for_each(|v| *v = 0.0);
        let lo = i.saturating_sub(r);
        let hi = (i + r).min(h - 1);
        for ii in lo..=hi {
            let kv = k[ii + r - i];
            let row = &src[ii * w..(ii + 1) * w];
            for (o, &v) in out.iter_mut().zip(row) {
                *o += kv * v;
            }
        }
    }
}

/// Three box means of width 2r+1 along columns (zero outside) from `src` into `dst` (both
/// `h x w`), strip by strip ([`STRIP`] columns) so that each strip's three passes stay in
/// cache; `strip` (at least `h * STRIP` values) holds the middle pass.
fn box3_cols(src: &[f32], dst: &mut [f32], strip: &mut [f32], h: usize, w: usize, r: usize) {
    for j0 in (0..w).step_by(STRIP) {
        let n = (j0 + STRIP).min(w) - j0;
        box_strip_to(src, w, j0, dst, w, j0, h, r, n);
        box_strip_to(dst, w, j0, strip, n, 0, h, r, n);
        box_strip_to(strip, n, 0, dst, w, j0, h, r, n);
    }
}

/// One box pass (mean of width 2r+1 down the columns, zero outside) over `n` columns
/// starting at `src_j0` of `src` (row stride `src_w`) into `n` columns starting at `dst_j0`
/// of `dst` (row stride `dst_w`), `h` rows; the running sums stay on the stack.
#[allow(clippy::too_many_arguments)]
fn box_strip_to(
    src: &[f32],
    src_w: usize,
    src_j0: usize,
    dst: &mut [f32],
    dst_w: usize,
    dst_j0: usize,
    h: usize,
    r: usize,
    n: usize,
) {
    let norm = 1.0 / (2 * r + 1) as f32;
    let row = |i: usize| &src[i * src_w + src_j0..i * src_w + src_j0 + n];
    let mut acc = [0.0f32; STRIP];
    let acc = &mut acc[..n];
    for i in 0..r.min(h) {
        acc.iter_mut().zip(row(i)).for_each(|(a, &v)| *a += v);
    }
    for i in 0..h {
        if i + r < h {
            acc.iter_mut().zip(row(i + r)).for_each(|(a, &v)| *a += v);
        }
        if i > r {
            acc.iter_mut()
                .zip(row(i - r - 1))
                .for_each(|(a, &v)| *a -= v);
        }
        let out = &mut dst[i * dst_w + dst_j0..i * dst_w + dst_j0 + n];
        out.iter_mut()
            .zip(acc.iter())
            .for_each(|(o, &a)| *o = a * norm);
    }
}

/// Columns per strip of the box passes.
const STRIP: usize = 64;

/// Gradient magnitude by central differences (zero on the border).
///
/// Isotropic: the gradient of a transposed image is the transposed gradient.
pub fn gradient_magnitude(img: &Array2<f32>) -> Array2<f32> {
    let (h, w) = img.dim();
    let src = img.as_standard_layout();
    let mut out = Vec::new();
    gradient_magnitude_into(src.as_slice().expect("standard layout"), h, w, &mut out);
    Array2::from_shape_vec((h, w), out).expect("shape")
}

/// [`gradient_magnitude`] of the row-major `h x w` image `src` into `out` (resized, reused).
pub fn gradient_magnitude_into(src: &[f32], h: usize, w: usize, out: &mut Vec<f32>) {
    out.clear();
    out.resize(h * w, 0.0);
    if h < 3 || w < 3 {
        return;
    }
    for i in 1..h - 1 {
        let up = &src[(i - 1) * w..i * w];
        let mid = &src[i * w..(i + 1) * w];
        let down = &src[(i + 1) * w..(i + 2) * w];
        let o = &mut out[i * w + 1..(i + 1) * w - 1];
        for (k, o) in o.iter_mut().enumerate() {
            let gx = mid[k + 2] - mid[k];
            let gy = down[k + 1] - up[k + 1];
            *o = 0.5 * (gx * gx + gy * gy).sqrt();
        }
    }
}

/// Top-left corner `(i, j)` and fractions `(fu, fv)` of the bilinear neighbourhood of
/// fractional pixel `(u, v)`, or `None` unless `0 <= u <= h-1` and `0 <= v <= w-1`.
pub fn bilinear_corner(u: f64, v: f64, h: usize, w: usize) -> Option<(usize, usize, f32, f32)> {
    if h < 2 || w < 2 || !(u >= 0.0 && v >= 0.0 && u <= (h - 1) as f64 && v <= (w - 1) as f64) {
        return None;
    }
    let i = (u.floor() as usize).min(h - 2);
    let j = (v.floor() as usize).min(w - 2);
    Some((i, j, (u - i as f64) as f32, (v - j as f64) as f32))
}

/// Bilinear sample of `img` at fractional pixel `(u, v)`; `None` outside the image.
pub fn bilinear(img: &Array2<f32>, u: f64, v: f64) -> Option<f32> {
    let (h, w) = img.dim();
    let (i, j, fu, fv) = bilinear_corner(u, v, h, w)?;
    let a = img[[i, j]] + (img[[i, j + 1]] - img[[i, j]]) * fv;
    let b = img[[i + 1, j]] + (img[[i + 1, j + 1]] - img[[i + 1, j]]) * fv;
    Some(a + (b - a) * fu)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn impulse(n: usize) -> Array2<f32> {
        let mut a = Array2::zeros((n, n));
        a[[n / 2, n / 2]] = 1.0;
        a
    }

    fn variance_along_rows(img: &Array2<f32>) -> f32 {
        let c = (img.nrows() / 2) as f32;
        let total: f32 = img.sum();
        img.indexed_iter()
            .map(|((i, _), &v)| v * (i as f32 - c).powi(2))
            .sum::<f32>()
            / total
    }

    #[test]
    fn blur_preserves_mass_and_has_the_requested_spread() {
        for sigma in [1.0f32, 1.4, 2.5, 6.0, 12.0] {
            let b = gaussian_blur(&impulse(161), sigma);
            assert!((b.sum() - 1.0).abs() < 1e-3, "mass at sigma {sigma}");
            let sd = variance_along_rows(&b).sqrt();
            assert!((sd - sigma).abs() < 0.25 * sigma, "sigma {sigma}: got {sd}");
        }
    }

    #[test]
    fn blur_of_a_non_square_image_keeps_its_shape_and_orientation() {
        let mut img = Array2::<f32>::zeros((40, 90));
        img[[10, 70]] = 1.0;
        let b = gaussian_blur(&img, 2.0);
        assert_eq!(b.dim(), (40, 90));
        let (mut best, mut at) = (0.0, (0, 0));
        for ((i, j), &v) in b.indexed_iter() {
            if v > best {
                best = v;
                at = (i, j);
            }
        }
        assert_eq!(at, (10, 70));
    }

    #[test]
    fn transpose_moves_every_pixel_including_ragged_edges() {
        for (h, w) in [(1, 1), (3, 17), (16, 8), (19, 23), (401, 401)] {
            let src: Vec<f32> = (0..h * w).map(|k| k as f32).collect();
            let mut dst = vec![-1.0f32; h * w];
            transpose(&src, &mut dst, h, w);
            for i in 0..h {
                for j in 0..w {
                    assert_eq!(dst[j * h + i], src[i * w + j], "{h} x {w} at ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn blurring_the_transposed_image_gives_the_transposed_blur() {
        let (h, w) = (37, 53);
        let img = Array2::from_shape_fn((h, w), |(i, j)| ((i * 7 + j * 13) % 11) as f32);
        for sigma in [0.8f32, 3.0] {
            let mut t = vec![0.0; h * w];
            transpose(img.as_slice().unwrap(), &mut t, h, w);
            let (mut out, mut scratch) = (Vec::new(), Vec::new());
            // blur_transposed of the transposed image is the blur in the normal layout.
            blur_transposed(&t, w, h, sigma, &mut out, &mut scratch);
            let reference = gaussian_blur(&img, sigma);
            for (a, b) in out.iter().zip(reference.iter()) {
                assert!((a - b).abs() < 1e-4, "sigma {sigma}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn bilinear_interpolates_and_refuses_outside() {
        let img = Array2::from_shape_fn((3, 3), |(i, j)| (i * 10 + j) as f32);
        assert_eq!(bilinear(&img, 0.5, 0.5), Some(5.5));
        assert_eq!(bilinear(&img, 2.0, 2.0), Some(22.0));
        assert_eq!(bilinear(&img, -0.1, 1.0), None);
        assert_eq!(bilinear(&img, 1.0, 2.5), None);
        assert!(bilinear(&img, f64::NAN, 1.0).is_none());
    }
}
