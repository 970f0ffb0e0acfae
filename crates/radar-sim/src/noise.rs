//! Speckle and the sensor's logarithmic output.
//!
//! The receiver output of an FMCW radar is the power of a windowed FFT, so both thermal
//! noise and returns from rough surfaces are speckled: the power is exponentially
//! distributed around its mean, and correlated over a few range bins (the range
//! resolution). [`SpeckleBank`] holds a long precomputed sequence of such unit-mean
//! multipliers; each row reads it from a random offset (cheap, and statistically the same as
//! fresh noise). [`Quantiser`] maps power to the sensor's bytes: `floor(k log10(n))` of the
//! integer power `n`, so powers below 2 give exact zeros and low levels show the real
//! sensor's gaps (0, 6, 9, 12, 14, 15, 17, ...).

use rand::Rng;
use rand_distr::StandardNormal;

use crate::rng;

/// A long sequence of range-correlated complex Gaussian speckle (unit mean power).
#[derive(Debug, Clone)]
pub struct SpeckleBank {
    /// Interleaved (re, im), `E[re^2 + im^2] = 1`.
    values: Vec<[f32; 2]>,
}

impl SpeckleBank {
    /// `len` values (rounded up to a power of two) whose power correlation along the
    /// sequence has a full width at half maximum of `fwhm_bins`.
    pub fn new(len: usize, fwhm_bins: f64, seed: u64) -> Self {
        let len = len.next_power_of_two();
        let sigma = (fwhm_bins / (2.0 * (2.0f64 * 2.0f64.ln()).sqrt())).max(0.3);
        let half = (3.0 * sigma).ceil() as usize;
        let taps: Vec<f64> = (0..=2 * half)
            .map(|k| {
                let d = k as f64 - half as f64;
                (-d * d / (4.0 * sigma * sigma)).exp()
            })
            .collect();
        let norm: f64 = taps.iter().map(|t| t * t).sum::<f64>();
        let scale = 1.0 / (2.0 * norm).sqrt();
        let mut rng = rng::stream(seed, rng::tag::NOISE_BANK, 0);
        let n = len + taps.len();
        let re: Vec<f64> = (0..n)
            .map(|_| rng.sample::<f64, _>(StandardNormal))
            .collect();
        let im: Vec<f64> = (0..n)
            .map(|_| rng.sample::<f64, _>(StandardNormal))
            .collect();
        let values = (0..len)
            .map(|i| {
                let (mut a, mut b) = (0.0, 0.0);
                for (k, t) in taps.iter().enumerate() {
                    a += t * re[i + k];
                    b += t * im[i + k];
                }
                [(a * scale) as f32, (b * scale) as f32]
            })
            .collect();
        SpeckleBank { values }
    }

    /// Unit-mean exponential speckle multipliers for one row: the power of a weighted sum
    /// of bank slices (one per key, starting at a position derived from it, wrapping).
    /// Weights should have unit sum of squares; rows sharing keys are correlated, as
    /// neighbouring azimuths sharing part of the beam.
    pub fn speckle_into(&self, keys: &[(u64, f32)], out: &mut [f32]) {
        let mask = self.values.len() - 1;
        // accumulate the real parts in `out` and the imaginary parts in `im`, slice by
        // contiguous slice (vectorises; the bank wraps at most once per key)
        let mut im = vec![0f32; out.len()];
        out.fill(0.0);
        for &(k, w) in keys {
            let start = (rng::mix(k) as usize) & mask;
            for (offset, slice) in wrapped(&self.values, start, out.len()) {
                let n = slice.len();
                let (re_out, im_out) = (&mut out[offset..offset + n], &mut im[offset..offset + n]);
                for ((a, b), v) in re_out.iter_mut().zip(im_out.iter_mut()).zip(slice) {
                    *a += w * v[0];
                    *b += w * v[1];
                }
            }
        }
        for (a, b) in out.iter_mut().zip(&im) {
            *a = *a * *a + b * b;
        }
    }

    /// A bank of unit-mean receiver-noise multipliers averaged over `looks` independent
    /// looks (Gamma distributed with shape `looks`), precomputed from this bank.
    pub fn noise_bank(&self, looks: usize) -> NoiseBank {
        let n = self.values.len();
        let looks = looks.max(1);
        let values = (0..n)
            .map(|i| {
                let sum: f32 = (0..looks)
                    .map(|l| {
                        // looks far apart in the bank: independent
                        let v = self.values[(i + l * (n / looks + 7919)) & (n - 1)];
                        v[0] * v[0] + v[1] * v[1]
                    })
                    .sum();
                sum / looks as f32
            })
            .collect();
        NoiseBank { values }
    }
}

/// The contiguous pieces of `len` values of `bank` (non-empty) from `start`, wrapping at
/// its end as often as needed: `(offset in the output, slice)`.
fn wrapped<T>(bank: &[T], start: usize, len: usize) -> impl Iterator<Item = (usize, &[T])> {
    let mut pos = start % bank.len();
    let mut done = 0;
    std::iter::from_fn(move || {
        if done >= len {
            return None;
        }
        let n = (bank.len() - pos).min(len - done);
        let piece = (done, &bank[pos..pos + n]);
        done += n;
        pos = 0;
        Some(piece)
    })
}

/// Precomputed unit-mean receiver-noise multipliers (see [`SpeckleBank::noise_bank`]).
#[derive(Debug, Clone)]
pub struct NoiseBank {
    values: Vec<f32>,
}

impl NoiseBank {
    /// Noise multipliers for one row, read from a position derived from `key` (wrapping).
    pub fn fill(&self, key: u64, out: &mut [f32]) {
        let start = (rng::mix(key) as usize) & (self.values.len() - 1);
        for (offset, slice) in wrapped(&self.values, start, out.len()) {
            out[offset..offset + slice.len()].copy_from_slice(slice);
        }
    }
}

/// Power to output byte: `0` below 2, else `min(max, floor(k log10(floor(p))))`.
#[derive(Debug, Clone)]
pub struct Quantiser {
    bytes_per_decade: f64,
    max_byte: u8,
    table: Vec<u8>,
}

const TABLE_LEN: usize = 4096;

impl Quantiser {
    /// A quantiser with `k = bytes_per_decade` and saturation at `max_byte`.
    pub fn new(bytes_per_decade: f64, max_byte: u8) -> Self {
        let table = (0..TABLE_LEN)
            .map(|n| {
                if n < 2 {
                    0
                } else {
                    (bytes_per_decade * (n as f64).log10())
                        .floor()
                        .min(max_byte as f64) as u8
                }
            })
            .collect();
        Quantiser {
            bytes_per_decade,
            max_byte,
            table,
        }
    }

    /// The byte for power `p` (linear units).
    #[inline]
    pub fn byte(&self, p: f32) -> u8 {
        if p < TABLE_LEN as f32 {
            if p < 2.0 {
                0
            } else {
                self.table[p as usize]
            }
        } else {
            (self.bytes_per_decade as f32 * p.log10())
                .min(self.max_byte as f32)
                .floor() as u8
        }
    }

    /// The power whose byte is `b` (the inverse, for levels given in bytes).
    pub fn power_of_byte(&self, b: f64) -> f64 {
        10f64.powf(b / self.bytes_per_decade)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speckle_has_unit_mean_and_exponential_spread() {
        let bank = SpeckleBank::new(1 << 16, 6.0, 1);
        let mut v = vec![0f32; 1 << 16];
        bank.speckle_into(&[(3, 0.8), (4, 0.6)], &mut v);
        let mean = v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
        let below = v.iter().filter(|&&x| x < 1.0).count() as f64 / v.len() as f64;
        assert!((mean - 1.0).abs() < 0.05, "mean {mean}");
        // exponential: P(X < 1) = 1 - 1/e = 0.632
        assert!((below - 0.632).abs() < 0.03, "P(X<1) {below}");
        // correlated at 1 bin, decorrelated at 20
        let corr = |lag: usize| {
            let m = mean as f32;
            let num: f64 = (0..v.len() - lag)
                .map(|i| ((v[i] - m) * (v[i + lag] - m)) as f64)
                .sum();
            let den: f64 = v.iter().map(|&x| ((x - m) * (x - m)) as f64).sum();
            num / den
        };
        assert!(corr(1) > 0.8 && corr(20).abs() < 0.1);
    }

    #[test]
    fn noise_looks_average_to_a_narrower_unit_mean_distribution() {
        let bank = SpeckleBank::new(1 << 16, 6.0, 2);
        let (mut one, mut two) = (vec![0f32; 1 << 16], vec![0f32; 1 << 16]);
        bank.noise_bank(1).fill(11, &mut one);
        bank.noise_bank(2).fill(11, &mut two);
        let stats = |v: &[f32]| {
            let m = v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / v.len() as f64;
            (m, var)
        };
        let ((m1, v1), (m2, v2)) = (stats(&one), stats(&two));
        assert!(
            (m1 - 1.0).abs() < 0.05 && (m2 - 1.0).abs() < 0.05,
            "{m1} {m2}"
        );
        // exponential: variance 1; mean of two independent looks: 1/2
        assert!(
            (v1 - 1.0).abs() < 0.1 && (v2 - 0.5).abs() < 0.06,
            "{v1} {v2}"
        );
    }

    #[test]
    fn speckle_rows_wrap_around_the_bank() {
        let bank = SpeckleBank::new(1 << 10, 6.0, 3);
        // longer than the bank: wraps more than once
        let mut v = vec![0f32; 2500];
        bank.speckle_into(&[(5, 1.0)], &mut v);
        assert!(v.iter().all(|x| x.is_finite() && *x >= 0.0));
        // the row repeats the bank with its period
        assert_eq!(v[..500], v[1024..1524]);
        assert!(v[2000..].iter().any(|&x| x > 0.0));
        let mut n = vec![0f32; 2500];
        bank.noise_bank(2).fill(5, &mut n);
        assert!(n.iter().all(|x| x.is_finite() && *x >= 0.0));
    }

    #[test]
    fn quantiser_matches_the_real_sensor_levels() {
        let q = Quantiser::new(20.3, 136);
        let levels: Vec<u8> = (1..12).map(|n| q.byte(n as f32 + 0.5)).collect();
        assert_eq!(levels, vec![0, 6, 9, 12, 14, 15, 17, 18, 19, 20, 21]);
        assert_eq!(q.byte(1e12), 136);
        assert_eq!(q.byte(0.0), 0);
        assert!((q.power_of_byte(20.3) - 10.0).abs() < 1e-9);
    }
}
