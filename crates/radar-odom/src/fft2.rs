//! Square 2D real FFTs (realfft along rows, rustfft along columns) with reusable buffers.
//!
//! A spectrum of an `n x n` real image is stored transposed: `h = n / 2 + 1` rows of `n`
//! complex values, row `k` holding the column FFT of horizontal frequency `k`. Both
//! directions are unnormalised; `inverse(forward(x)) = n^2 x`.

use std::sync::Arc;

use realfft::num_complex::Complex32;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::{Fft, FftPlanner};

use crate::error::OdomError;

/// FFT plans for one square size.
pub(crate) struct Fft2 {
    n: usize,
    h: usize,
    r2c: Arc<dyn RealToComplex<f32>>,
    c2r: Arc<dyn ComplexToReal<f32>>,
    col_fwd: Arc<dyn Fft<f32>>,
    col_inv: Arc<dyn Fft<f32>>,
}

/// Per-thread scratch buffers for [`Fft2`].
pub(crate) struct Fft2Work {
    row_in: Vec<f32>,
    row_out: Vec<Complex32>,
    real_scratch: Vec<Complex32>,
    col_scratch: Vec<Complex32>,
    /// Row-major `n x h` half spectra (before / after the column transforms).
    half: Vec<Complex32>,
}

fn fft_err(e: realfft::FftError) -> OdomError {
    OdomError::Fft(e.to_string())
}

impl Fft2 {
    /// Plans transforms of `n x n` images (`n >= 2`, even).
    pub(crate) fn new(n: usize) -> Self {
        let mut real = RealFftPlanner::<f32>::new();
        let mut cplx = FftPlanner::<f32>::new();
        Self {
            n,
            h: n / 2 + 1,
            r2c: real.plan_fft_forward(n),
            c2r: real.plan_fft_inverse(n),
            col_fwd: cplx.plan_fft_forward(n),
            col_inv: cplx.plan_fft_inverse(n),
        }
    }

    /// Side of the square.
    pub(crate) fn n(&self) -> usize {
        self.n
    }

    /// Number of complex values in a spectrum (`h * n`).
    pub(crate) fn spectrum_len(&self) -> usize {
        self.h * self.n
    }

    /// Scratch buffers sized for these plans.
    pub(crate) fn workspace(&self) -> Fft2Work {
        let real_scratch = self.r2c.get_scratch_len().max(self.c2r.get_scratch_len());
        let col_scratch = self
            .col_fwd
            .get_inplace_scratch_len()
            .max(self.col_inv.get_inplace_scratch_len());
        Fft2Work {
            row_in: vec![0.0; self.n],
            row_out: vec![Complex32::new(0.0, 0.0); self.h],
            real_scratch: vec![Complex32::new(0.0, 0.0); real_scratch],
            col_scratch: vec![Complex32::new(0.0, 0.0); col_scratch],
            half: vec![Complex32::new(0.0, 0.0); self.n * self.h],
        }
    }

    /// Forward transform of the row-major `n x n` `image` into `spectrum` (`h * n`).
    pub(crate) fn forward(
        &self,
        image: &[f32],
        work: &mut Fft2Work,
        spectrum: &mut [Complex32],
    ) -> Result<(), OdomError> {
        let (n, h) = (self.n, self.h);
        for (r, row) in image.chunks_exact(n).enumerate() {
            if row.iter().all(|&v| v == 0.0) {
                work.half[r * h..(r + 1) * h].fill(Complex32::new(0.0, 0.0));
                continue;
            }
            work.row_in.copy_from_slice(row);
            self.r2c
                .process_with_scratch(
                    &mut work.row_in,
                    &mut work.half[r * h..(r + 1) * h],
                    &mut work.real_scratch,
                )
                .map_err(fft_err)?;
        }
        // transpose n x h -> h x n
        for r in 0..n {
            for k in 0..h {
                spectrum[k * n + r] = work.half[r * h + k];
            }
        }
        self.col_fwd
            .process_with_scratch(spectrum, &mut work.col_scratch);
        Ok(())
    }

    /// Inverse transform of `spectrum` (destroyed) into the row-major `n x n` `out`
    /// (unnormalised: scaled by `n^2`).
    pub(crate) fn inverse(
        &self,
        spectrum: &mut [Complex32],
        work: &mut Fft2Work,
        out: &mut [f32],
    ) -> Result<(), OdomError> {
        let (n, h) = (self.n, self.h);
        self.col_inv
            .process_with_scratch(spectrum, &mut work.col_scratch);
        for k in 0..h {
            for r in 0..n {
                work.half[r * h + k] = spectrum[k * n + r];
            }
        }
        for (r, row) in out.chunks_exact_mut(n).enumerate() {
            work.row_out.copy_from_slice(&work.half[r * h..(r + 1) * h]);
            // Hermitian symmetry makes these real; rounding leaves a tiny imaginary part.
            work.row_out[0].im = 0.0;
            work.row_out[h - 1].im = 0.0;
            self.c2r
                .process_with_scratch(&mut work.row_out, row, &mut work.real_scratch)
                .map_err(fft_err)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_scales_by_n_squared() {
        let n = 16;
        let fft = Fft2::new(n);
        let mut work = fft.workspace();
        let image: Vec<f32> = (0..n * n)
            .map(|i| ((i * 7919) % 97) as f32 / 97.0)
            .collect();
        let mut spec = vec![Complex32::new(0.0, 0.0); fft.spectrum_len()];
        fft.forward(&image, &mut work, &mut spec).unwrap();
        // DC term = sum of the image
        let sum: f32 = image.iter().sum();
        assert!((spec[0].re - sum).abs() < 1e-3);
        let mut back = vec![0.0; n * n];
        fft.inverse(&mut spec, &mut work, &mut back).unwrap();
        for (a, b) in image.iter().zip(&back) {
            assert!((a * (n * n) as f32 - b).abs() < 1e-2, "{a} {b}");
        }
    }
}
