//! Soft descriptor matching (Under the Radar, Algorithm 1).
//!
//! For each source keypoint, the cosine similarity `c = d_s . D_d(p)` to every destination
//! pixel `p` of the search region gives a softmax `softmax(c / T)`; the soft destination
//! location is the softmax-weighted mean pixel. The destination descriptor `d_d` and score
//! `s_d` are sampled (bilinearly) there and the match weight is
//! `w = 1/2 (d_s . d_d + 1) s_s s_d`. Locations are returned in metres (pix2world).
//!
//! The search region is the whole destination map (exactly Algorithm 1) or, when a prior
//! pose predicts where each point should land, a disc of `search_radius_m` around the
//! prediction, which makes matching cheap and removes far-away look-alikes.

use nalgebra::Point2;
use radar_io::Pose2;
use rayon::prelude::*;

use crate::frame::{Frame, Keypoints};

/// One weighted soft correspondence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftMatch {
    /// Source keypoint, metres in the source frame.
    pub source: Point2<f64>,
    /// Soft destination location, metres in the destination frame.
    pub destination: Point2<f64>,
    /// `1/2 (d_s . d_d + 1) s_s s_d`, in `[0, 1]`.
    pub weight: f64,
    /// Spread of the softmax distribution: square root of the largest eigenvalue of its
    /// spatial covariance, metres. Large along walls and other structures that do not fix
    /// the location in every direction (0 when the match is exact).
    pub spread_m: f64,
}

/// Where to look for each source point in the destination map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SearchRegion<'a> {
    /// The whole destination map (Algorithm 1 as published).
    Everywhere,
    /// A disc of this radius (metres) around `prior * source_point`, `prior` = `T_dst_src`.
    Around {
        /// Predicted `T_dst_src`.
        prior: Pose2,
        /// Disc radius, metres.
        radius_m: f64,
    },
    /// A disc of this radius around each source point's own predicted destination location
    /// (metres, destination frame; one per source keypoint), e.g. where each scan's motion
    /// distortion moves it.
    Predicted {
        /// Predicted destination location of each source keypoint.
        centres: &'a [Point2<f64>],
        /// Disc radius, metres.
        radius_m: f64,
    },
}

/// Soft matches of every source keypoint into the destination's dense maps.
///
/// `temperature` is the softmax temperature `T` on cosine similarity (e.g. 0.02). Points
/// whose search region falls outside the destination map get no match.
pub fn soft_matches(
    source: &Keypoints,
    destination: &Frame,
    region: SearchRegion<'_>,
    temperature: f32,
) -> Vec<SoftMatch> {
    if let SearchRegion::Predicted { centres, .. } = region {
        assert_eq!(
            centres.len(),
            source.len(),
            "one predicted centre per source keypoint"
        );
    }
    let g = *destination.geometry();
    let w = g.width_px as i64;
    let d = destination.dim();
    let inv_t = 1.0 / temperature.max(1e-6);
    let flat = destination
        .descriptors()
        .as_slice()
        .expect("frames keep standard layout");
    (0..source.len())
        .into_par_iter()
        .map_init(
            || (Vec::<f32>::new(), Vec::<(u32, u32)>::new(), vec![0.0f32; d]),
            |(sims, cells, d_d), k| {
                let p = source.points[k];
                let d_s = source.descriptor(k);
                let (centre, r2) = match region {
                    SearchRegion::Everywhere => (None, f64::INFINITY),
                    SearchRegion::Around { prior, radius_m } => {
                        let r = radius_m / g.resolution_m;
                        (Some(g.metric_to_pixel(&(prior * p))), r * r)
                    }
                    SearchRegion::Predicted { centres, radius_m } => {
                        let r = radius_m / g.resolution_m;
                        (Some(g.metric_to_pixel(&centres[k])), r * r)
                    }
                };
                // Similarities over the region, row by row (each row of the disc is one
                // contiguous run of descriptors).
                sims.clear();
                cells.clear();
                let (lo_i, hi_i) = match centre {
                    None => (0, w - 1),
                    Some((u, _)) => {
                        let r = r2.sqrt();
                        (
                            ((u - r).ceil() as i64).max(0),
                            ((u + r).floor() as i64).min(w - 1),
                        )
                    }
                };
                let mut c_max = f32::NEG_INFINITY;
                for i in lo_i..=hi_i {
                    let (lo_j, hi_j) = match centre {
                        None => (0, w - 1),
                        Some((u, v)) => {
                            let di = i as f64 - u;
                            let half = (r2 - di * di).max(0.0).sqrt();
                            (
                                ((v - half).ceil() as i64).max(0),
                                ((v + half).floor() as i64).min(w - 1),
                            )
                        }
                    };
                    if lo_j > hi_j {
                        continue;
                    }
                    let start = (i * w + lo_j) as usize * d;
                    let end = (i * w + hi_j + 1) as usize * d;
                    for (jj, desc) in flat[start..end].chunks_exact(d).enumerate() {
                        let c = dot(d_s, desc);
                        c_max = c_max.max(c);
                        sims.push(c);
                        cells.push((i as u32, (lo_j + jj as i64) as u32));
                    }
                }
                if sims.is_empty() {
                    return None;
                }
                // Softmax weights (one exponential per cell), then the weighted mean and
                // spatial covariance in one pass, relative to the first cell (numerics).
                sims.iter_mut()
                    .for_each(|c| *c = exp_non_positive((*c - c_max) * inv_t));
                let (oi, oj) = (cells[0].0 as f64, cells[0].1 as f64);
                let (mut sw, mut su, mut sv) = (0.0f64, 0.0f64, 0.0f64);
                let (mut suu, mut suv, mut svv) = (0.0f64, 0.0f64, 0.0f64);
                for (&e, &(i, j)) in sims.iter().zip(cells.iter()) {
                    let e = e as f64;
                    let (du, dv) = (i as f64 - oi, j as f64 - oj);
                    sw += e;
                    su += e * du;
                    sv += e * dv;
                    suu += e * du * du;
                    suv += e * du * dv;
                    svv += e * dv * dv;
                }
                let (mu, mv) = (su / sw, sv / sw);
                let cuu = (suu / sw - mu * mu).max(0.0);
                let cvv = (svv / sw - mv * mv).max(0.0);
                let cuv = suv / sw - mu * mv;
                let (u, v) = (oi + mu, oj + mv);
                let half_trace = 0.5 * (cuu + cvv);
                let det = cuu * cvv - cuv * cuv;
                let lambda_max = half_trace + (half_trace * half_trace - det).max(0.0).sqrt();
                let spread_m = lambda_max.sqrt() * g.resolution_m;
                let s_d = destination.sample(u, v, d_d)?;
                let weight =
                    0.5 * (dot(d_s, d_d) as f64 + 1.0) * source.scores[k] as f64 * s_d as f64;
                Some(SoftMatch {
                    source: p,
                    destination: g.pixel_to_metric(u, v),
                    weight: weight.clamp(0.0, 1.0),
                    spread_m,
                })
            },
        )
        .flatten()
        .collect()
}

/// `exp(x)` for `x <= 0` (softmax weights), branch-free so the loop vectorises: `2^(x log2 e)`
/// split into an integer power (exponent bits) and a degree-6 polynomial on `|f| <= ln 2 / 2`;
/// relative error below 1e-6; `x < -87` gives 0.
pub(crate) fn exp_non_positive(x: f32) -> f32 {
    let underflow = x < -87.0 || x.is_nan();
    let x = x.max(-87.0);
    // Round to nearest by truncation (x <= 0; `round` is a library call without SSE4.1).
    let n = (x * std::f32::consts::LOG2_E - 0.5) as i32 as f32;
    // Cody-Waite: ln 2 in two parts (n * hi is exact) keeps f accurate for large |n|.
    let f = (x - n * 0.693_145_75) - n * 1.428_606_8e-6;
    // exp(f) on |f| <= ln2/2: Taylor to degree 6.
    let p = f * (1.0 / 720.0) + 1.0 / 120.0;
    let p = f * p + 1.0 / 24.0;
    let p = f * p + 1.0 / 6.0;
    let p = f * p + 0.5;
    let p = f * p + 1.0;
    let p = f * p + 1.0;
    let scale = f32::from_bits((((n as i32) + 127).max(0) as u32) << 23);
    if underflow {
        0.0
    } else {
        p * scale
    }
}

/// Dot product of two equally long slices.
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_exp_matches_the_library_exp() {
        let mut worst = 0.0f32;
        for i in 0..87_000 {
            let x = -(i as f32) * 1e-3;
            let (a, b) = (exp_non_positive(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 2e-6, "worst relative error {worst}");
        assert_eq!(exp_non_positive(0.0), 1.0);
        assert_eq!(exp_non_positive(-1e6), 0.0);
        assert_eq!(exp_non_positive(f32::NEG_INFINITY), 0.0);
    }
}
