//! Place embeddings for loop-closure search.
//!
//! - **Classical** ([`RingSectorDescriptor`], [`place_embedding`]): a polar ring-sector
//!   grid (Scan Context for radar) of the power above each azimuth's mean; the embedding
//!   is made rotation-invariant by keeping, per ring, the ring mean (ring key) and the
//!   magnitudes of the first Fourier harmonics of the sector profile, each ring's part
//!   L2-normalised on its own (by default, so one ring cannot outweigh the rest); centred
//!   and L2-normalised so cosine similarity is a correlation. The grid itself also gives the
//!   coarse relative yaw of two scans from its best circular shift ([`RingSectorDescriptor::yaw_to`]).
//! - **Learned** ([`max_pooled_embedding`]): per-channel max over the dense descriptor map,
//!   L2-normalised.

use radar_io::PolarScan;
use serde::{Deserialize, Serialize};

use crate::error::{KeypointError, Result};
use crate::frame::{l2_normalise, Frame};

/// Settings of the ring-sector descriptor.
///
/// The defaults were chosen on cross-session recall in traffic (`radar-map`'s `recall`
/// example, seven simulated days on three worlds, 4-20 vehicles): a bus alongside lights up
/// one near ring and shadows the far ones over a wide sector, and with one norm over the
/// whole embedding that ring decided the match. Recall@1 within 5 m, re-ranked as the
/// localiser does: 0.818-0.969 with [`RingSectorConfig::LEGACY`] (20 rings, 6 harmonics,
/// one norm), 0.966-1.000 with the defaults. Maps built before the defaults still use
/// `LEGACY`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RingSectorConfig {
    /// Number of range rings between 0 and `max_range_m`. Default 40 (2 m each).
    pub rings: usize,
    /// Number of azimuth sectors over the full turn. Default 60 (6 degrees each).
    pub sectors: usize,
    /// Outer radius, metres. Default 80.
    pub max_range_m: f64,
    /// Fourier harmonics of the sector profile kept per ring (excluding the mean).
    /// Default 14.
    pub harmonics: usize,
    /// Give every ring the same weight: each ring's part of the embedding (and its profile
    /// in [`RingSectorDescriptor::yaw_to`]) is L2-normalised on its own, so no single ring
    /// (a vehicle alongside, the shadow it casts) outweighs the rest. Default true.
    pub ring_normalised: bool,
}

impl Default for RingSectorConfig {
    fn default() -> Self {
        Self {
            rings: 40,
            sectors: 60,
            max_range_m: 80.0,
            harmonics: 14,
            ring_normalised: true,
        }
    }
}

impl RingSectorConfig {
    /// The descriptor before ring normalisation (20 rings, 6 harmonics, one norm over the
    /// whole embedding): what maps written before `place_recognition.embedding_rings`
    /// existed were described with.
    pub const LEGACY: RingSectorConfig = RingSectorConfig {
        rings: 20,
        sectors: 60,
        max_range_m: 80.0,
        harmonics: 6,
        ring_normalised: false,
    };

    /// Checks every field; the error names the field and value.
    pub fn validate(&self) -> Result<()> {
        if self.rings == 0 || self.sectors < 4 {
            return Err(KeypointError::InvalidConfig(format!(
                "ring-sector grid needs rings >= 1 and sectors >= 4, got {} x {}",
                self.rings, self.sectors
            )));
        }
        if !(self.max_range_m.is_finite() && self.max_range_m > 0.0) {
            return Err(KeypointError::InvalidConfig(format!(
                "max_range_m must be positive, got {}",
                self.max_range_m
            )));
        }
        if self.harmonics >= self.sectors / 2 {
            return Err(KeypointError::InvalidConfig(format!(
                "harmonics must be below sectors / 2 = {}, got {}",
                self.sectors / 2,
                self.harmonics
            )));
        }
        Ok(())
    }
}

/// A polar ring-sector grid of one scan: mean power above the azimuth's mean (power / 255)
/// per (ring, sector); sector s covers azimuths `[s, s + 1) * 2 pi / sectors`.
#[derive(Debug, Clone, PartialEq)]
pub struct RingSectorDescriptor {
    config: RingSectorConfig,
    /// Ring-major `rings x sectors` values.
    cells: Vec<f32>,
}

impl RingSectorDescriptor {
    /// Builds the grid from a polar scan.
    pub fn from_scan(scan: &PolarScan, config: &RingSectorConfig) -> Result<Self> {
        config.validate()?;
        scan.validate(std::path::Path::new("<place embedding input>"))?;
        let (nr, ns) = (config.rings, config.sectors);
        let mut sum = vec![0.0f64; nr * ns];
        let mut count = vec![0u32; nr * ns];
        // the bins of each ring: consecutive, nearest ring first, up to max_range_m
        let mut ring_bins: Vec<(usize, std::ops::Range<usize>)> = Vec::new();
        for k in 0..scan.bins {
            let r = scan.bin_range(k);
            if r >= config.max_range_m {
                break;
            }
            let ring = ((r / config.max_range_m) * nr as f64) as usize;
            match ring_bins.last_mut() {
                Some((last, bins)) if *last == ring => bins.end = k + 1,
                _ => ring_bins.push((ring, k..k + 1)),
            }
        }
        let two_pi = 2.0 * std::f64::consts::PI;
        let mut excess = [0.0f64; 256];
        for (i, az) in scan.azimuths().into_iter().enumerate() {
            let s = (((az / two_pi) * ns as f64) as usize).min(ns - 1);
            let row = scan.row(i);
            // an integer sum: exact in any order (chunks of 256 fit u16 lanes)
            let total: u64 = row
                .chunks(256)
                .map(|c| c.iter().map(|&p| p as u16).sum::<u16>() as u64)
                .sum();
            let mean = total as f64 / row.len().max(1) as f64;
            // each bin's term, (p - mean)+ / 255, by power value
            for (p, e) in excess.iter_mut().enumerate() {
                *e = (p as f64 - mean).max(0.0) / 255.0;
            }
            for (r, bins) in &ring_bins {
                // the cell's running sum, bin after bin as before
                let cell = r * ns + s;
                let mut acc = sum[cell];
                for &p in &row[bins.clone()] {
                    acc += excess[p as usize];
                }
                sum[cell] = acc;
                count[cell] += bins.len() as u32;
            }
        }
        let cells = sum
            .iter()
            .zip(&count)
            .map(|(&s, &c)| if c > 0 { (s / c as f64) as f32 } else { 0.0 })
            .collect();
        Ok(Self {
            config: config.clone(),
            cells,
        })
    }

    /// The grid values, ring-major `rings x sectors`.
    pub fn cells(&self) -> &[f32] {
        &self.cells
    }

    /// The rotation-invariant embedding: per ring the mean and the magnitudes of harmonics
    /// `1..=harmonics` of the sector profile (that ring's part L2-normalised on its own
    /// when `ring_normalised`); centred and L2-normalised.
    pub fn embedding(&self) -> Vec<f32> {
        let (nr, ns, nh) = (
            self.config.rings,
            self.config.sectors,
            self.config.harmonics,
        );
        // the DFT's twiddles: harmonic h at sector s turns by (h * s mod ns) / ns
        let twiddles: Vec<(f64, f64)> = (0..ns)
            .map(|j| {
                let a = 2.0 * std::f64::consts::PI * j as f64 / ns as f64;
                (a.cos(), a.sin())
            })
            .collect();
        let mut out = Vec::with_capacity(nr * (nh + 1));
        for r in 0..nr {
            let ring = &self.cells[r * ns..(r + 1) * ns];
            let start = out.len();
            out.push(ring.iter().sum::<f32>() / ns as f32);
            for h in 1..=nh {
                let (mut re, mut im) = (0.0f64, 0.0f64);
                for (s, &v) in ring.iter().enumerate() {
                    let (c, si) = twiddles[(h * s) % ns];
                    re += v as f64 * c;
                    im -= v as f64 * si;
                }
                out.push(((re * re + im * im).sqrt() / ns as f64) as f32);
            }
            if self.config.ring_normalised {
                // an empty ring (nothing above the azimuth means) is left as it is
                l2_normalise(&mut out[start..]);
            }
        }
        let mean = out.iter().sum::<f32>() / out.len() as f32;
        out.iter_mut().for_each(|v| *v -= mean);
        l2_normalise(&mut out);
        out
    }

    /// Coarse yaw of `other`'s frame in this scan's frame (the yaw of `T_self_other`),
    /// radians in `(-pi, pi]`, from the best circular sector shift (parabolic sub-sector
    /// refinement), with the normalised correlation at that shift. `None` when the grids
    /// were built with different settings.
    pub fn yaw_to(&self, other: &RingSectorDescriptor) -> Option<(f64, f64)> {
        let (nr, ns) = (self.config.rings, self.config.sectors);
        if other.config != self.config {
            return None;
        }
        let normalised = self.config.ring_normalised;
        let centred = |cells: &[f32]| -> Vec<f64> {
            let mut v = Vec::with_capacity(cells.len());
            for r in 0..nr {
                let ring = &cells[r * ns..(r + 1) * ns];
                let m = ring.iter().map(|&x| x as f64).sum::<f64>() / ns as f64;
                let start = v.len();
                v.extend(ring.iter().map(|&x| x as f64 - m));
                if normalised {
                    let n = v[start..].iter().map(|x| x * x).sum::<f64>().sqrt();
                    if n > 1e-12 {
                        v[start..].iter_mut().for_each(|x| *x /= n);
                    }
                }
            }
            v
        };
        let (a, b) = (centred(&self.cells), centred(&other.cells));
        let norm = (a.iter().map(|x| x * x).sum::<f64>() * b.iter().map(|x| x * x).sum::<f64>())
            .sqrt()
            .max(1e-12);
        // A point at sector s in `other` appears at sector s + k here: C(k) = sum a[s] b[s - k]
        // over each ring, summed as two runs without wrapping indices.
        let corr: Vec<f64> = (0..ns)
            .map(|k| {
                let mut c = 0.0;
                for r in 0..nr {
                    let (ar, br) = (&a[r * ns..(r + 1) * ns], &b[r * ns..(r + 1) * ns]);
                    let head: f64 = ar[k..].iter().zip(&br[..ns - k]).map(|(x, y)| x * y).sum();
                    let tail: f64 = ar[..k].iter().zip(&br[ns - k..]).map(|(x, y)| x * y).sum();
                    c += head + tail;
                }
                c / norm
            })
            .collect();
        let (k, &best) = corr.iter().enumerate().max_by(|x, y| x.1.total_cmp(y.1))?;
        let (l, r) = (corr[(k + ns - 1) % ns], corr[(k + 1) % ns]);
        let den = l - 2.0 * best + r;
        let frac = if den < 0.0 {
            (0.5 * (l - r) / den).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let mut yaw = (k as f64 + frac) * 2.0 * std::f64::consts::PI / ns as f64;
        if yaw > std::f64::consts::PI {
            yaw -= 2.0 * std::f64::consts::PI;
        }
        Some((yaw, best))
    }
}

/// The classical place embedding of a scan (ring-sector, rotation-invariant, L2-normalised).
pub fn place_embedding(scan: &PolarScan, config: &RingSectorConfig) -> Result<Vec<f32>> {
    Ok(RingSectorDescriptor::from_scan(scan, config)?.embedding())
}

/// The learned place embedding: per-channel max of a frame's dense descriptors, L2-normalised.
pub fn max_pooled_embedding(frame: &Frame) -> Vec<f32> {
    let d = frame.dim();
    let mut out = vec![f32::NEG_INFINITY; d];
    let flat = frame.descriptors().as_slice().expect("standard layout");
    for px in flat.chunks_exact(d) {
        out.iter_mut().zip(px).for_each(|(o, &v)| *o = o.max(v));
    }
    l2_normalise(&mut out);
    out
}

/// Cosine similarity of two embeddings (both L2-normalised: their dot product).
pub fn cosine(a: &[f32], b: &[f32]) -> f32 {
    crate::matching::dot(a, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The grid as first written: one bin at a time, ring looked up per bin.
    fn reference_cells(scan: &PolarScan, config: &RingSectorConfig) -> Vec<f32> {
        let (nr, ns) = (config.rings, config.sectors);
        let mut sum = vec![0.0f64; nr * ns];
        let mut count = vec![0u32; nr * ns];
        let two_pi = 2.0 * std::f64::consts::PI;
        for (i, az) in scan.azimuths().into_iter().enumerate() {
            let s = (((az / two_pi) * ns as f64) as usize).min(ns - 1);
            let row = scan.row(i);
            let mean = row.iter().map(|&p| p as f64).sum::<f64>() / row.len().max(1) as f64;
            for (k, &p) in row.iter().enumerate() {
                let r = scan.bin_range(k);
                if r < config.max_range_m {
                    let ring = ((r / config.max_range_m) * nr as f64) as usize;
                    sum[ring * ns + s] += (p as f64 - mean).max(0.0) / 255.0;
                    count[ring * ns + s] += 1;
                }
            }
        }
        sum.iter()
            .zip(&count)
            .map(|(&s, &c)| if c > 0 { (s / c as f64) as f32 } else { 0.0 })
            .collect()
    }

    /// A grid of independent uniform cells, ring-major.
    fn grid(config: &RingSectorConfig, seed: u64) -> RingSectorDescriptor {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let cells = (0..config.rings * config.sectors)
            .map(|_| rng.gen_range(0.0..0.1f32))
            .collect();
        RingSectorDescriptor {
            config: config.clone(),
            cells,
        }
    }

    #[test]
    fn a_ring_ten_times_brighter_does_not_move_the_ring_normalised_embedding() {
        for (config, normalised) in [
            (RingSectorConfig::default(), true),
            (RingSectorConfig::LEGACY, false),
        ] {
            let a = grid(&config, 3);
            let mut b = a.clone();
            // a bus alongside: one near ring lit up
            let ns = config.sectors;
            b.cells[2 * ns..3 * ns].iter_mut().for_each(|v| *v *= 10.0);
            let similarity = cosine(&a.embedding(), &b.embedding());
            let (_, correlation) = a.yaw_to(&b).unwrap();
            if normalised {
                assert!(similarity > 1.0 - 1e-5, "{similarity}");
                assert!(correlation > 1.0 - 1e-9, "{correlation}");
                // and the correlation still tells two places apart
                let other = grid(&config, 4);
                let (_, c) = a.yaw_to(&other).unwrap();
                assert!(c < 0.5, "another place correlates {c}");
            } else {
                assert!(similarity < 0.9, "{similarity}");
                assert!(correlation < 0.9, "{correlation}");
            }
        }
    }

    /// The embedding and correlation as first written (direct trigonometry, wrapped
    /// indices), with ring normalisation as in the library.
    fn reference(a: &RingSectorDescriptor, b: &RingSectorDescriptor) -> (Vec<f64>, Vec<f64>) {
        let c = &a.config;
        let (nr, ns, nh) = (c.rings, c.sectors, c.harmonics);
        let mut e = Vec::new();
        for r in 0..nr {
            let ring = &a.cells[r * ns..(r + 1) * ns];
            let mut block = vec![ring.iter().map(|&v| v as f64).sum::<f64>() / ns as f64];
            for h in 1..=nh {
                let (mut re, mut im) = (0.0f64, 0.0f64);
                for (s, &v) in ring.iter().enumerate() {
                    let ang = 2.0 * std::f64::consts::PI * (h * s) as f64 / ns as f64;
                    re += v as f64 * ang.cos();
                    im -= v as f64 * ang.sin();
                }
                block.push((re * re + im * im).sqrt() / ns as f64);
            }
            if c.ring_normalised {
                let n = block.iter().map(|x| x * x).sum::<f64>().sqrt();
                block.iter_mut().for_each(|x| *x /= n);
            }
            e.extend(block);
        }
        let centred = |cells: &[f32]| -> Vec<f64> {
            let mut v = Vec::new();
            for r in 0..nr {
                let ring: Vec<f64> = cells[r * ns..(r + 1) * ns]
                    .iter()
                    .map(|&x| x as f64)
                    .collect();
                let m = ring.iter().sum::<f64>() / ns as f64;
                let mut ring: Vec<f64> = ring.iter().map(|x| x - m).collect();
                if c.ring_normalised {
                    let n = ring.iter().map(|x| x * x).sum::<f64>().sqrt();
                    ring.iter_mut().for_each(|x| *x /= n);
                }
                v.extend(ring);
            }
            v
        };
        let (x, y) = (centred(&a.cells), centred(&b.cells));
        let norm =
            (x.iter().map(|v| v * v).sum::<f64>() * y.iter().map(|v| v * v).sum::<f64>()).sqrt();
        let corr = (0..ns)
            .map(|k| {
                let mut acc = 0.0;
                for r in 0..nr {
                    for s in 0..ns {
                        acc += x[r * ns + s] * y[r * ns + (s + ns - k) % ns];
                    }
                }
                acc / norm
            })
            .collect();
        (e, corr)
    }

    #[test]
    fn the_embedding_and_correlation_match_their_direct_formulas() {
        for config in [RingSectorConfig::default(), RingSectorConfig::LEGACY] {
            let (a, b) = (grid(&config, 11), grid(&config, 12));
            let (mut e, corr) = reference(&a, &b);
            let mean = e.iter().sum::<f64>() / e.len() as f64;
            e.iter_mut().for_each(|v| *v -= mean);
            let n = e.iter().map(|v| v * v).sum::<f64>().sqrt();
            let got = a.embedding();
            assert_eq!(got.len(), e.len());
            for (g, r) in got.iter().zip(&e) {
                assert!((*g as f64 - r / n).abs() < 1e-6, "{g} vs {}", r / n);
            }
            let best = corr.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let (_, c) = a.yaw_to(&b).unwrap();
            assert!((c - best).abs() < 1e-12, "{c} vs {best}");
        }
    }

    #[test]
    fn yaw_to_finds_a_circular_sector_shift_and_the_embedding_ignores_it() {
        for config in [RingSectorConfig::default(), RingSectorConfig::LEGACY] {
            let a = grid(&config, 5);
            let ns = config.sectors;
            for shift in [0, 1, 17, ns - 1] {
                // `b`'s sector s is `a`'s sector s - shift: a point of b appears `shift`
                // sectors earlier in a, i.e. b's frame is turned by -shift sectors in a's
                let mut b = a.clone();
                for r in 0..config.rings {
                    for s in 0..ns {
                        b.cells[r * ns + s] = a.cells[r * ns + (s + ns - shift) % ns];
                    }
                }
                let (yaw, c) = a.yaw_to(&b).unwrap();
                let mut expected = -(shift as f64) * 2.0 * std::f64::consts::PI / ns as f64;
                if expected <= -std::f64::consts::PI {
                    expected += 2.0 * std::f64::consts::PI;
                }
                assert!(
                    (yaw - expected).abs() < 1e-9,
                    "{shift}: {yaw} vs {expected}"
                );
                assert!(c > 1.0 - 1e-9, "{c}");
                assert!(cosine(&a.embedding(), &b.embedding()) > 1.0 - 1e-5);
            }
        }
    }

    #[test]
    fn ring_sector_cells_are_bit_identical_to_the_per_bin_sum() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(8);
        let (rows, bins) = (400usize, 2100usize);
        let power: Vec<u8> = (0..rows * bins)
            .map(|_| {
                if rng.gen_bool(0.02) {
                    rng.gen_range(100..=255)
                } else {
                    rng.gen_range(0..60)
                }
            })
            .collect();
        let scan = PolarScan {
            timestamps: (0..rows as i64).map(|i| 1_000_000 + i * 625).collect(),
            encoders: (0..rows).map(|i| (i * 5600 / rows) as u16).collect(),
            valid_bytes: vec![255; rows],
            power,
            bins,
            range_resolution: 0.0432,
        };
        for config in [
            RingSectorConfig::default(),
            RingSectorConfig {
                rings: 7,
                sectors: 13,
                max_range_m: 200.0,
                harmonics: 3,
                ring_normalised: false,
            },
        ] {
            let cells = RingSectorDescriptor::from_scan(&scan, &config)
                .unwrap()
                .cells;
            let expected = reference_cells(&scan, &config);
            assert_eq!(cells.len(), expected.len());
            assert!(
                cells
                    .iter()
                    .zip(&expected)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{config:?}"
            );
        }
    }
}
