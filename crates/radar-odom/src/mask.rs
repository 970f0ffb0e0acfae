//! Masks applied to a scan before matching: which returns take part in the correlation.
//!
//! `raw` keeps the power as recorded; `classical` keeps, per azimuth, the k strongest bins
//! and/or the bins above a cell-averaging CFAR threshold, in polar, before conversion to
//! Cartesian. A `learned` mask (an ONNX model on the Cartesian image) plugs in through
//! [`ImageMask`].

use std::path::PathBuf;

use ndarray::Array2;
use radar_io::PolarScan;
use serde::{Deserialize, Serialize};

use crate::error::OdomError;

/// Which mask to apply (TOML: `kind = "raw" | "classical" | "learned"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum MaskConfig {
    /// The power itself (the SDK's `power / 255`).
    Raw,
    /// k-strongest and/or CA-CFAR per azimuth, in polar.
    Classical(ClassicalMaskConfig),
    /// An ONNX mask model on the Cartesian image (DESIGN.md section 5).
    Learned {
        /// Path of the `.onnx` file.
        model: PathBuf,
    },
}

impl Default for MaskConfig {
    /// `classical` with its defaults.
    fn default() -> Self {
        MaskConfig::Classical(ClassicalMaskConfig::default())
    }
}

/// Cell-averaging CFAR along range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CfarConfig {
    /// Bins skipped on each side of the cell under test (default 4).
    pub guard_bins: usize,
    /// Training bins averaged on each side beyond the guard (default 16).
    pub train_bins: usize,
    /// A bin is kept when its power exceeds `scale` times the training mean (default 1.6).
    pub scale: f32,
}

impl Default for CfarConfig {
    fn default() -> Self {
        Self {
            guard_bins: 4,
            train_bins: 16,
            scale: 1.6,
        }
    }
}

/// The classical (hand-made) mask.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClassicalMaskConfig {
    /// Bins kept per azimuth, the strongest first (default 40; 0 = no k-strongest
    /// selection). Ties at the threshold keep the nearer bins.
    pub k_strongest: usize,
    /// Bins at or below this raw power (0-255) are never kept (default 0).
    pub min_power: u8,
    /// Optional CA-CFAR applied first (default none).
    pub cfar: Option<CfarConfig>,
}

impl Default for ClassicalMaskConfig {
    fn default() -> Self {
        Self {
            k_strongest: 40,
            min_power: 0,
            cfar: None,
        }
    }
}

/// A mask that works on the Cartesian image (the hook for learned masks): multiplies the
/// `w x w` image of power in `[0, 1]` by a mask in `[0, 1]`, in place.
pub trait ImageMask: Send {
    /// Applies the mask to one Cartesian image.
    fn apply(&mut self, image: &mut Array2<f32>) -> Result<(), OdomError>;
}

/// Writes the masked power (`power / 255`, or 0 where masked out) of bins
/// `first_bin..first_bin + out_bins` of every azimuth of `scan` into `out`
/// (row-major `rows x out_bins`; bins beyond the scan are 0). `prefix` is reused scratch.
pub(crate) fn apply_polar_mask(
    config: &MaskConfig,
    scan: &PolarScan,
    first_bin: usize,
    out_bins: usize,
    out: &mut [f32],
    prefix: &mut Vec<u32>,
) -> Result<(), OdomError> {
    let rows = scan.rows();
    if out.len() != rows * out_bins {
        return Err(OdomError::InvalidInput(format!(
            "mask buffer of {} values for {rows} x {out_bins}",
            out.len()
        )));
    }
    let end = (first_bin + out_bins).min(scan.bins);
    for (i, dst) in out.chunks_exact_mut(out_bins).enumerate() {
        dst.fill(0.0);
        if first_bin >= end {
            continue;
        }
        let src = &scan.row(i)[first_bin..end];
        match config {
            MaskConfig::Raw | MaskConfig::Learned { .. } => {
                for (d, &p) in dst.iter_mut().zip(src) {
                    *d = p as f32 * (1.0 / 255.0);
                }
            }
            MaskConfig::Classical(c) => classical_row(c, src, dst, prefix),
        }
    }
    Ok(())
}

/// Classical mask of one azimuth: CFAR (optional) then k-strongest among the survivors.
/// `prefix` is scratch space for the CFAR's running sums (resized as needed).
fn classical_row(c: &ClassicalMaskConfig, src: &[u8], dst: &mut [f32], prefix: &mut Vec<u32>) {
    if c.cfar.is_some() {
        prefix.clear();
        prefix.push(0);
        let mut acc = 0u32;
        for &p in src {
            acc += p as u32;
            prefix.push(acc);
        }
    }
    let n = src.len();
    let candidate = |k: usize, p: u8| -> bool {
        if p <= c.min_power {
            return false;
        }
        let Some(cf) = c.cfar else { return true };
        let (g, t) = (cf.guard_bins, cf.train_bins);
        let lo = (k.saturating_sub(g + t), k.saturating_sub(g));
        let hi = ((k + g + 1).min(n), (k + g + 1 + t).min(n));
        let sum = prefix[lo.1] - prefix[lo.0] + prefix[hi.1] - prefix[hi.0];
        let count = (lo.1 - lo.0 + hi.1 - hi.0) as f32;
        count == 0.0 || p as f32 * count > cf.scale * sum as f32
    };
    if c.k_strongest == 0 {
        for (k, &p) in src.iter().enumerate() {
            if candidate(k, p) {
                dst[k] = p as f32 / 255.0;
            }
        }
        return;
    }
    // histogram of candidate powers -> the threshold that keeps k bins
    let mut hist = [0u32; 256];
    let mut total = 0usize;
    for (k, &p) in src.iter().enumerate() {
        if candidate(k, p) {
            hist[p as usize] += 1;
            total += 1;
        }
    }
    if total == 0 {
        return;
    }
    let mut kept = 0usize;
    let mut thr = 255usize;
    loop {
        kept += hist[thr] as usize;
        if kept >= c.k_strongest || thr == 0 {
            break;
        }
        thr -= 1;
    }
    // bins strictly above thr are all kept; ties at thr fill up to k, nearest first
    let above = kept - hist[thr] as usize;
    let mut ties_left = c.k_strongest.saturating_sub(above);
    for (k, &p) in src.iter().enumerate() {
        let pu = p as usize;
        if pu < thr || !candidate(k, p) {
            continue;
        }
        if pu == thr {
            if ties_left == 0 {
                continue;
            }
            ties_left -= 1;
        }
        dst[k] = p as f32 / 255.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn k_strongest_keeps_exactly_k_with_ties_nearest_first() {
        let c = ClassicalMaskConfig {
            k_strongest: 3,
            min_power: 0,
            cfar: None,
        };
        let src = [5u8, 9, 1, 7, 7, 7, 0, 9];
        let mut dst = [0.0f32; 8];
        classical_row(&c, &src, &mut dst, &mut Vec::new());
        let kept: Vec<usize> = (0..8).filter(|&k| dst[k] > 0.0).collect();
        assert_eq!(kept, vec![1, 3, 7]);
        assert!((dst[1] - 9.0 / 255.0).abs() < 1e-7);
    }

    #[test]
    fn cfar_keeps_a_peak_over_a_flat_floor_only() {
        let c = ClassicalMaskConfig {
            k_strongest: 0,
            min_power: 0,
            cfar: Some(CfarConfig {
                guard_bins: 1,
                train_bins: 4,
                scale: 2.0,
            }),
        };
        let mut src = [10u8; 32];
        src[16] = 60;
        let mut dst = [0.0f32; 32];
        classical_row(&c, &src, &mut dst, &mut Vec::new());
        let kept: Vec<usize> = (0..32).filter(|&k| dst[k] > 0.0).collect();
        assert_eq!(kept, vec![16]);
    }

    #[test]
    fn all_zero_row_keeps_nothing() {
        let c = ClassicalMaskConfig::default();
        let src = [0u8; 100];
        let mut dst = [1.0f32; 100];
        dst.fill(0.0);
        classical_row(&c, &src, &mut dst, &mut Vec::new());
        assert!(dst.iter().all(|&v| v == 0.0));
    }
}
