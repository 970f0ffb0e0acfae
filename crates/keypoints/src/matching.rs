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
pub enum SearchRegion {
    /// The whole destination map (Algorithm 1 as published).
    Everywhere,
    /// A disc of this radius (metres) around `prior * source_point`, `prior` = `T_dst_src`.
    Around {
        /// Predicted `T_dst_src`.
        prior: Pose2,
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
    region: SearchRegion,
    temperature: f32,
) -> Vec<SoftMatch> {
    let g = *destination.geometry();
    let w = g.width_px as i64;
    let inv_t = 1.0 / temperature.max(1e-6);
    (0..source.len())
        .into_par_iter()
        .filter_map(|k| {
            let p = source.points[k];
            let d_s = source.descriptor(k);
            let (lo_i, hi_i, lo_j, hi_j, centre, r2) = match region {
                SearchRegion::Everywhere => (0, w - 1, 0, w - 1, (0.0, 0.0), f64::INFINITY),
                SearchRegion::Around { prior, radius_m } => {
                    let (u, v) = g.metric_to_pixel(&(prior * p));
                    let r = radius_m / g.resolution_m;
                    let lo_i = ((u - r).ceil() as i64).max(0);
                    let hi_i = ((u + r).floor() as i64).min(w - 1);
                    let lo_j = ((v - r).ceil() as i64).max(0);
                    let hi_j = ((v + r).floor() as i64).min(w - 1);
                    (lo_i, hi_i, lo_j, hi_j, (u, v), r * r)
                }
            };
            if lo_i > hi_i || lo_j > hi_j {
                return None;
            }
            let in_region = |i: i64, j: i64| {
                let (di, dj) = (i as f64 - centre.0, j as f64 - centre.1);
                di * di + dj * dj <= r2
            };
            // Similarities over the region, then a numerically stable softmax.
            let mut sims: Vec<(f32, u32, u32)> =
                Vec::with_capacity(((hi_i - lo_i + 1) * (hi_j - lo_j + 1)) as usize);
            let mut c_max = f32::NEG_INFINITY;
            for i in lo_i..=hi_i {
                for j in lo_j..=hi_j {
                    if in_region(i, j) {
                        let c = dot(d_s, destination.descriptor_at(i as usize, j as usize));
                        c_max = c_max.max(c);
                        sims.push((c, i as u32, j as u32));
                    }
                }
            }
            if sims.is_empty() {
                return None;
            }
            let (mut sw, mut su, mut sv) = (0.0f64, 0.0f64, 0.0f64);
            for &(c, i, j) in &sims {
                let e = ((c - c_max) * inv_t).exp() as f64;
                sw += e;
                su += e * i as f64;
                sv += e * j as f64;
            }
            let (u, v) = (su / sw, sv / sw);
            let (mut cuu, mut cuv, mut cvv) = (0.0f64, 0.0f64, 0.0f64);
            for &(c, i, j) in &sims {
                let e = ((c - c_max) * inv_t).exp() as f64;
                let (du, dv) = (i as f64 - u, j as f64 - v);
                cuu += e * du * du;
                cuv += e * du * dv;
                cvv += e * dv * dv;
            }
            let (cuu, cuv, cvv) = (cuu / sw, cuv / sw, cvv / sw);
            let half_trace = 0.5 * (cuu + cvv);
            let det = cuu * cvv - cuv * cuv;
            let lambda_max = half_trace + (half_trace * half_trace - det).max(0.0).sqrt();
            let spread_m = lambda_max.sqrt() * g.resolution_m;
            let mut d_d = vec![0.0f32; destination.dim()];
            let s_d = destination.sample(u, v, &mut d_d)?;
            let weight = 0.5 * (dot(d_s, &d_d) as f64 + 1.0) * source.scores[k] as f64 * s_d as f64;
            Some(SoftMatch {
                source: p,
                destination: g.pixel_to_metric(u, v),
                weight: weight.clamp(0.0, 1.0),
                spread_m,
            })
        })
        .collect()
}

/// Dot product of two equally long slices.
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
