//! Masks applied to a scan before matching: which returns take part in the correlation.
//!
//! `raw` keeps the power as recorded; `classical` keeps, per azimuth, the k strongest bins
//! and/or the bins above a cell-averaging CFAR threshold, in polar, before conversion to
//! Cartesian. A `learned` mask (an ONNX model on the Cartesian image) plugs in through
//! [`ImageMask`].

use std::path::PathBuf;

use ndarray::Array2;
use radar_io::PolarScan;
use rayon::prelude::*;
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
    /// Of the kept bins, keep only those that are the strongest kept bin within this many
    /// bins along range (ties: the nearer), i.e. each return's peak, not its range tail
    /// (default 0: off). Every return trails a tail outwards (mean byte excess 16-40 bins
    /// beyond bright peaks over as far before them, `radar_sim::realism::range_tail_excess`:
    /// +3.9 on the real tiny scans, +13 to +17 on the simulator's world model v2, +4 to +6
    /// on v3), so the k strongest bins sit outwards of the reflector, by an amount that
    /// changes with the bearing between the two scans of a match: a forward and, with
    /// lopsided structure, a yaw bias. With 20 (0.9 m) on
    /// 16 simulated drives never tuned on (README "Traffic robustness"), drift at 20
    /// vehicles 3.89 -> 1.12, 2.45 -> 1.02, 2.50 -> 1.21, 1.08 -> 0.80 %, and 14 of the 16
    /// drives better; but two quiet drives worse (0.26 -> 0.51, 0.43 -> 0.64 %) and the
    /// real tiny pairs' worst error 0.158 -> 0.398 m (median 0.092 -> 0.089): the real
    /// tail is weaker than v2's and the real scenes lose structure the sparse peaks do not
    /// carry (k = 30 without peaks also gives 0.264 m), so it stays opt-in, for drives in
    /// dense traffic. On v3 (the real tail) the gain in traffic is smaller but stays (three
    /// drives at 20 vehicles: 0.90 -> 0.69, 1.80 -> 1.52, 1.37 -> 0.65 %).
    pub peak_window_bins: usize,
}

impl Default for ClassicalMaskConfig {
    fn default() -> Self {
        Self {
            k_strongest: 40,
            min_power: 0,
            cfar: None,
            peak_window_bins: 0,
        }
    }
}

/// A mask that works on the Cartesian image (the hook for learned masks): multiplies the
/// `w x w` image of power in `[0, 1]` by a mask in `[0, 1]`, in place.
///
/// A single-input mask looks at each scan alone ([`Self::apply`]); a dual-input mask
/// ([`Self::inputs`] = 2) looks at the pair being matched and masks both together
/// ([`Self::apply_pair`]), so the same scan is masked differently as the later image of one
/// match and the earlier image of the next.
pub trait ImageMask: Send {
    /// Applies the mask to one Cartesian image (single-input masks).
    fn apply(&mut self, image: &mut Array2<f32>) -> Result<(), OdomError>;

    /// Scans the mask looks at together: 1 (default) or 2 (earlier, later).
    fn inputs(&self) -> usize {
        1
    }

    /// `Some(c)`: this mask is computed from the power image and multiplies the image of
    /// the classical mask `c` ([`Self::apply_gate`]), which replaces the configured polar
    /// mask; `None` (default): it multiplies the image it is given ([`Self::apply`]).
    fn gates(&self) -> Option<ClassicalMaskConfig> {
        None
    }

    /// Masks that [`Self::gates`] a classical image: multiplies `image` in place by the
    /// mask computed from `power` (same size). The default refuses: the mask gates nothing.
    fn apply_gate(
        &mut self,
        power: &Array2<f32>,
        image: &mut Array2<f32>,
    ) -> Result<(), OdomError> {
        let _ = (power, image);
        Err(OdomError::InvalidInput(
            "this mask does not gate a classical image".into(),
        ))
    }

    /// Masks the pair `(earlier, later)` of one match in place. The default masks each
    /// image alone with [`Self::apply`].
    fn apply_pair(
        &mut self,
        earlier: &mut Array2<f32>,
        later: &mut Array2<f32>,
    ) -> Result<(), OdomError> {
        self.apply(earlier)?;
        self.apply(later)
    }
}

/// Writes the masked power (`power / 255`, or 0 where masked out) of bins
/// `first_bin..first_bin + out_bins` of every azimuth of `scan` into `out`
/// (row-major `rows x out_bins`; bins beyond the scan are 0). Rows run in parallel.
pub(crate) fn apply_polar_mask(
    config: &MaskConfig,
    scan: &PolarScan,
    first_bin: usize,
    out_bins: usize,
    out: &mut [f32],
) -> Result<(), OdomError> {
    let rows = scan.rows();
    if out.len() != rows * out_bins {
        return Err(OdomError::InvalidInput(format!(
            "mask buffer of {} values for {rows} x {out_bins}",
            out.len()
        )));
    }
    let end = (first_bin + out_bins).min(scan.bins);
    out.par_chunks_mut(out_bins)
        .enumerate()
        .for_each(|(i, dst)| {
            dst.fill(0.0);
            if first_bin >= end {
                return;
            }
            let src = &scan.row(i)[first_bin..end];
            mask_row(config, src, &mut dst[..src.len()]);
        });
    Ok(())
}

/// The masked power of one azimuth `src` into `dst` (same length).
fn mask_row(config: &MaskConfig, src: &[u8], dst: &mut [f32]) {
    match config {
        MaskConfig::Raw | MaskConfig::Learned { .. } => {
            for (d, &p) in dst.iter_mut().zip(src) {
                *d = p as f32 * (1.0 / 255.0);
            }
        }
        MaskConfig::Classical(c) => {
            classical_row(c, src, dst);
            if c.peak_window_bins > 0 {
                let mut kept: Vec<(usize, f32)> = dst
                    .iter()
                    .enumerate()
                    .filter(|(_, &v)| v != 0.0)
                    .map(|(b, &v)| (b, v))
                    .collect();
                dst.fill(0.0);
                keep_peaks(c.peak_window_bins, &mut kept);
                for (b, v) in kept {
                    dst[b] = v;
                }
            }
        }
    }
}

/// Keeps the `(bin, value)` pairs (in range order) that are the strongest within
/// `window` bins of themselves among the pairs (ties: the nearer bin stays).
fn keep_peaks(window: usize, kept: &mut Vec<(usize, f32)>) {
    let n = kept.len();
    let mut keep = vec![true; n];
    for i in 0..n {
        let (b, v) = kept[i];
        let mut j = i;
        while j > 0 && b - kept[j - 1].0 <= window {
            j -= 1;
            if kept[j].1 >= v {
                keep[i] = false;
                break;
            }
        }
        if !keep[i] {
            continue;
        }
        let mut j = i + 1;
        while j < n && kept[j].0 - b <= window {
            if kept[j].1 > v {
                keep[i] = false;
                break;
            }
            j += 1;
        }
    }
    let mut k = 0;
    kept.retain(|_| {
        k += 1;
        keep[k - 1]
    });
}

/// Classical mask of one azimuth: CFAR (optional) then k-strongest among the survivors.
/// `dst` (same length as `src`) receives `power / 255` of the kept bins, 0 elsewhere.
fn classical_row(c: &ClassicalMaskConfig, src: &[u8], dst: &mut [f32]) {
    if c.cfar.is_none() && c.k_strongest > 0 {
        k_strongest_row(c.k_strongest, c.min_power, src, dst);
        return;
    }
    let n = src.len();
    // pass 1: candidates (above min_power and the CFAR threshold) into dst, and their
    // histogram; the CFAR training sums slide along with k
    let mut hist = [0u32; 256];
    let mut total = 0usize;
    let (g, t) = c
        .cfar
        .map(|cf| (cf.guard_bins, cf.train_bins))
        .unwrap_or((0, 0));
    let sum_range = |a: usize, b: usize| -> u32 { src[a..b].iter().map(|&p| p as u32).sum() };
    let (mut lo_a, mut lo_b) = (0usize, 0usize);
    let (mut hi_a, mut hi_b) = ((g + 1).min(n), (g + 1 + t).min(n));
    let (mut lo_sum, mut hi_sum) = (0u32, sum_range(hi_a, hi_b));
    for k in 0..n {
        if c.cfar.is_some() {
            // windows [k-g-t, k-g) and [k+g+1, k+g+1+t), clipped to the row
            let (na, nb) = (k.saturating_sub(g + t), k.saturating_sub(g));
            while lo_b < nb {
                lo_sum += src[lo_b] as u32;
                lo_b += 1;
            }
            while lo_a < na {
                lo_sum -= src[lo_a] as u32;
                lo_a += 1;
            }
            let (na, nb) = ((k + g + 1).min(n), (k + g + 1 + t).min(n));
            while hi_b < nb {
                hi_sum += src[hi_b] as u32;
                hi_b += 1;
            }
            while hi_a < na {
                hi_sum -= src[hi_a] as u32;
                hi_a += 1;
            }
        }
        let p = src[k];
        let keep = p > c.min_power
            && match c.cfar {
                None => true,
                Some(cf) => {
                    let count = (lo_b - lo_a + hi_b - hi_a) as f32;
                    count == 0.0 || p as f32 * count > cf.scale * (lo_sum + hi_sum) as f32
                }
            };
        dst[k] = if keep { p as f32 / 255.0 } else { 0.0 };
        if keep {
            hist[p as usize] += 1;
            total += 1;
        }
    }
    if c.k_strongest == 0 || total <= c.k_strongest {
        return;
    }
    // the threshold that keeps k bins
    let mut kept = 0usize;
    let mut thr = 255usize;
    loop {
        kept += hist[thr] as usize;
        if kept >= c.k_strongest || thr == 0 {
            break;
        }
        thr -= 1;
    }
    // pass 2: bins strictly above thr stay; ties at thr fill up to k, nearest first
    let above = kept - hist[thr] as usize;
    let mut ties_left = c.k_strongest.saturating_sub(above);
    for (d, &p) in dst.iter_mut().zip(src) {
        if *d == 0.0 {
            continue;
        }
        let pu = p as usize;
        if pu < thr || (pu == thr && ties_left == 0) {
            *d = 0.0;
        } else if pu == thr {
            ties_left -= 1;
        }
    }
}

/// Which bins the k-strongest mask (without CFAR) keeps in one azimuth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum KStrongest {
    /// Fewer than k bins are above `min_power`: every bin above it stays.
    AllAbove(u8),
    /// Bins strictly above `threshold` stay, and the first (nearest) `ties` bins equal to it.
    Threshold { threshold: u8, ties: usize },
}

impl KStrongest {
    /// The selection of the `k` strongest bins of `src` above `min_power` (ties at the
    /// threshold keep the nearer bins), from one histogram pass.
    fn of(k: usize, min_power: u8, src: &[u8]) -> Self {
        // four interleaved histograms: runs of equal noise values would otherwise make every
        // increment wait for the previous one
        let mut hists = [[0u32; 256]; 4];
        let mut quads = src.chunks_exact(4);
        for q in &mut quads {
            hists[0][q[0] as usize] += 1;
            hists[1][q[1] as usize] += 1;
            hists[2][q[2] as usize] += 1;
            hists[3][q[3] as usize] += 1;
        }
        for &p in quads.remainder() {
            hists[0][p as usize] += 1;
        }
        let count = |v: usize| -> usize { hists.iter().map(|h| h[v] as usize).sum() };
        let mut kept = 0usize;
        let mut thr = 255usize;
        while thr > min_power as usize {
            kept += count(thr);
            if kept >= k {
                break;
            }
            thr -= 1;
        }
        if thr <= min_power as usize {
            return KStrongest::AllAbove(min_power);
        }
        KStrongest::Threshold {
            threshold: thr as u8,
            ties: k - (kept - count(thr)),
        }
    }

    /// The smallest power that can stay.
    fn lowest_kept(&self) -> u8 {
        match *self {
            // min_power < 255 here: a bin above it exists (or nothing is kept at all)
            KStrongest::AllAbove(min_power) => min_power.saturating_add(1),
            KStrongest::Threshold { threshold, .. } => threshold,
        }
    }

    /// Calls `keep(bin, power)` for every kept bin of `src`, in range order.
    fn for_each_kept(&self, src: &[u8], mut keep: impl FnMut(usize, u8)) {
        let lowest = self.lowest_kept();
        if matches!(self, KStrongest::AllAbove(255)) {
            return;
        }
        let (threshold, mut ties) = match *self {
            KStrongest::AllAbove(_) => (lowest, usize::MAX),
            KStrongest::Threshold { threshold, ties } => (threshold, ties),
        };
        const CHUNK: usize = 32;
        for (c, chunk) in src.chunks(CHUNK).enumerate() {
            // most chunks hold noise only: one vectorised maximum skips them
            if chunk.iter().fold(0u8, |m, &p| m.max(p)) < lowest {
                continue;
            }
            for (o, &p) in chunk.iter().enumerate() {
                if p > threshold || (p == threshold && ties > 0) {
                    if p == threshold {
                        ties -= 1;
                    }
                    keep(c * CHUNK + o, p);
                }
            }
        }
    }
}

/// The k-strongest mask without CFAR: one histogram pass, one writing pass.
fn k_strongest_row(k: usize, min_power: u8, src: &[u8], dst: &mut [f32]) {
    dst.fill(0.0);
    KStrongest::of(k, min_power, src).for_each_kept(src, |b, p| dst[b] = p as f32 / 255.0);
}

/// The bins of one azimuth `src` that `config` keeps, as `(bin, value)` in range order
/// (value as [`apply_polar_mask`] writes it; the bins it sets to 0 are left out), into
/// `kept`. `scratch` is a dense row for the masks without a sparse form.
pub(crate) fn kept_bins(
    config: &MaskConfig,
    src: &[u8],
    kept: &mut Vec<(usize, f32)>,
    scratch: &mut Vec<f32>,
) {
    kept.clear();
    if let MaskConfig::Classical(c) = config {
        if c.cfar.is_none() && c.k_strongest > 0 {
            KStrongest::of(c.k_strongest, c.min_power, src)
                .for_each_kept(src, |b, p| kept.push((b, p as f32 / 255.0)));
            if c.peak_window_bins > 0 {
                keep_peaks(c.peak_window_bins, kept);
            }
            return;
        }
    }
    scratch.resize(src.len(), 0.0);
    mask_row(config, src, scratch);
    kept.extend(
        scratch
            .iter()
            .enumerate()
            .filter(|(_, &v)| v != 0.0)
            .map(|(b, &v)| (b, v)),
    );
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
            peak_window_bins: 0,
        };
        let src = [5u8, 9, 1, 7, 7, 7, 0, 9];
        let mut dst = [0.0f32; 8];
        classical_row(&c, &src, &mut dst);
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
            peak_window_bins: 0,
        };
        let mut src = [10u8; 32];
        src[16] = 60;
        let mut dst = [0.0f32; 32];
        classical_row(&c, &src, &mut dst);
        let kept: Vec<usize> = (0..32).filter(|&k| dst[k] > 0.0).collect();
        assert_eq!(kept, vec![16]);
    }

    #[test]
    fn fast_k_strongest_equals_the_general_path() {
        let src: Vec<u8> = (0..997u32).map(|i| ((i * 7919) % 251) as u8).collect();
        for (k, min_power) in [(1, 0), (40, 0), (40, 200), (5000, 10)] {
            let c = ClassicalMaskConfig {
                k_strongest: k,
                min_power,
                cfar: None,
                peak_window_bins: 0,
            };
            let mut a = vec![0.0f32; src.len()];
            let mut b = vec![0.0f32; src.len()];
            classical_row(&c, &src, &mut a);
            // the general path: a CFAR that keeps everything
            let general = ClassicalMaskConfig {
                cfar: Some(CfarConfig {
                    guard_bins: 0,
                    train_bins: 1,
                    scale: 0.0,
                }),
                ..c
            };
            classical_row(&general, &src, &mut b);
            assert_eq!(a, b, "k {k} min_power {min_power}");
        }
    }

    #[test]
    fn kept_bins_are_the_nonzero_bins_of_the_dense_mask() {
        let noisy: Vec<u8> = (0..1641u32)
            .map(|i| ((i * 7919) % 97 + if i % 37 == 5 { 150 } else { 0 }) as u8)
            .collect();
        let flat = vec![12u8; 300];
        let configs = [
            MaskConfig::Raw,
            MaskConfig::default(),
            MaskConfig::Classical(ClassicalMaskConfig {
                k_strongest: 40,
                min_power: 96,
                cfar: None,
                peak_window_bins: 0,
            }),
            MaskConfig::Classical(ClassicalMaskConfig {
                k_strongest: 3000,
                min_power: 255,
                cfar: None,
                peak_window_bins: 0,
            }),
            MaskConfig::Classical(ClassicalMaskConfig {
                k_strongest: 25,
                min_power: 0,
                cfar: Some(CfarConfig::default()),
                peak_window_bins: 0,
            }),
        ];
        for config in &configs {
            for src in [&noisy[..], &flat[..], &noisy[..33]] {
                let mut dense = vec![0.0f32; src.len()];
                mask_row(config, src, &mut dense);
                let (mut kept, mut scratch) = (Vec::new(), Vec::new());
                kept_bins(config, src, &mut kept, &mut scratch);
                let expected: Vec<(usize, f32)> = dense
                    .iter()
                    .enumerate()
                    .filter(|(_, &v)| v != 0.0)
                    .map(|(b, &v)| (b, v))
                    .collect();
                assert_eq!(kept, expected, "{config:?}, {} bins", src.len());
            }
        }
    }

    #[test]
    fn peak_window_keeps_each_return_peak_and_drops_its_tail() {
        // two returns: a peak at bin 100 with a tail out to 112, and a weaker one at 140
        let mut src = vec![5u8; 300];
        for (b, p) in (96..=112).zip([
            60u8, 120, 200, 240, 250, 230, 200, 180, 160, 150, 140, 130, 120, 110, 100, 90, 80,
        ]) {
            src[b] = p;
        }
        src[140] = 150;
        src[141] = 150; // a tie: the nearer bin stays
        let config = |peak_window_bins| {
            MaskConfig::Classical(ClassicalMaskConfig {
                k_strongest: 30,
                min_power: 5,
                peak_window_bins,
                ..ClassicalMaskConfig::default()
            })
        };
        let (mut kept, mut scratch) = (Vec::new(), Vec::new());
        kept_bins(&config(0), &src, &mut kept, &mut scratch);
        assert!(kept.len() >= 19, "{kept:?}");
        kept_bins(&config(10), &src, &mut kept, &mut scratch);
        let bins: Vec<usize> = kept.iter().map(|k| k.0).collect();
        assert_eq!(bins, vec![100, 140]);
        // the dense path keeps the same bins
        let mut dense = vec![0.0; src.len()];
        mask_row(&config(10), &src, &mut dense);
        let nonzero: Vec<usize> = (0..src.len()).filter(|&b| dense[b] != 0.0).collect();
        assert_eq!(nonzero, vec![100, 140]);
        assert_eq!(dense[100], 250.0 / 255.0);
    }

    #[test]
    fn all_zero_row_keeps_nothing() {
        let c = ClassicalMaskConfig::default();
        let src = [0u8; 100];
        let mut dst = [1.0f32; 100];
        dst.fill(0.0);
        classical_row(&c, &src, &mut dst);
        assert!(dst.iter().all(|&v| v == 0.0));
    }
}
