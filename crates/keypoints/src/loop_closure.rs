//! Metric loop closure at any relative rotation, verified.
//!
//! 1. Both scans become frames (classical front end, rotation-invariant descriptors).
//! 2. Each keypoint of `b` is paired with its `candidates_per_point` most similar keypoints
//!    of `a` (cosine of descriptors).
//! 3. A Hough vote over yaw (a full turn in `yaw_step_deg` steps) and translation
//!    (`translation_cell_m` cells): each pair votes `t = q_a - R(yaw) p_b` with its
//!    similarity. The winning (yaw, t), refined by weighted SVD on the pairs that agree
//!    with it, is the prior.
//! 4. Soft matching + robust weighted SVD around that prior ([`register`]) gives the pose,
//!    covariance and quality; the result is refused unless it passes the acceptance checks.

use nalgebra::{Matrix3, Rotation2};
use radar_io::cartesian::CartesianGrid;
use radar_io::{PolarScan, Pose2};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::classical::{ClassicalConfig, ClassicalFrontEnd};
use crate::error::{KeypointError, Result};
use crate::frame::Frame;
use crate::grid::CartesianGeometry;
use crate::matching::{dot, SoftMatch};
use crate::motion::Sweep;
use crate::pose::weighted_kabsch;
use crate::register::{register_with_timing, RegistrationConfig, SweepMotion};

/// Settings of [`LoopCloser`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LoopClosureConfig {
    /// Cartesian resolution, metres per pixel. Default 0.25.
    pub resolution_m: f64,
    /// Cartesian width, pixels. Default 401.
    pub width_px: usize,
    /// Reflector height relative to the antenna for the slant-range projection of the
    /// Cartesian images, metres (`radar_io::CartesianConfig::slant_height_m`). Default 0.
    pub slant_height_m: f64,
    /// Classical front end.
    pub classical: ClassicalConfig,
    /// Most similar keypoints of `a` considered per keypoint of `b`. Default 3.
    pub candidates_per_point: usize,
    /// Yaw step of the Hough vote, degrees. Default 2.
    pub yaw_step_deg: f64,
    /// Translation cell of the Hough vote, metres. Default 1.0.
    pub translation_cell_m: f64,
    /// Refinement and acceptance (search radii around the Hough prior, quality checks).
    /// Default: radii [3.0, 1.5, 0.75, 0.75], min 40 inliers, min 0.4 inlier weight, at most
    /// 0.3 m residual, at least 0.35 of the keypoints as inliers.
    pub registration: RegistrationConfig,
}

impl Default for LoopClosureConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.25,
            width_px: 401,
            slant_height_m: 0.0,
            classical: ClassicalConfig::default(),
            candidates_per_point: 3,
            yaw_step_deg: 2.0,
            translation_cell_m: 1.0,
            registration: RegistrationConfig {
                search_radii_m: vec![3.0, 1.5, 0.75, 0.75],
                min_inliers: 40,
                min_inlier_weight: 0.4,
                max_residual_m: 0.3,
                min_inlier_fraction: 0.35,
                ..RegistrationConfig::default()
            },
        }
    }
}

/// A verified metric loop closure.
#[derive(Debug, Clone, PartialEq)]
pub struct Match {
    /// `T_a_b`: pose of scan b's frame in scan a's frame, metres/radians.
    pub pose: Pose2,
    /// Covariance of (x, y, yaw) of `pose`.
    pub covariance: Matrix3<f64>,
    /// Inlier share of the match weight, in `[0, 1]`.
    pub inlier_weight: f64,
    /// Number of inlier matches.
    pub inliers: usize,
    /// Weighted RMS inlier residual, metres.
    pub residual_m: f64,
    /// Yaw of the Hough prior, radians (the coarse rotation before refinement).
    pub coarse_yaw: f64,
}

/// Loop-closure registration with a reusable Cartesian map and front end.
#[derive(Debug)]
pub struct LoopCloser {
    config: LoopClosureConfig,
    front: ClassicalFrontEnd,
    grid: Option<CartesianGrid>,
}

impl LoopCloser {
    /// Validates the configuration.
    pub fn new(config: LoopClosureConfig) -> Result<Self> {
        config.registration.validate()?;
        if config.candidates_per_point == 0
            || !(config.yaw_step_deg > 0.0 && config.yaw_step_deg <= 45.0)
            || !(config.translation_cell_m > 0.0 && config.translation_cell_m.is_finite())
        {
            return Err(KeypointError::InvalidConfig(format!(
                "candidates_per_point must be >= 1 ({}), yaw_step_deg in (0, 45] ({}), translation_cell_m positive ({})",
                config.candidates_per_point, config.yaw_step_deg, config.translation_cell_m
            )));
        }
        let front = ClassicalFrontEnd::new(
            CartesianGeometry {
                resolution_m: config.resolution_m,
                width_px: config.width_px,
            },
            config.classical.clone(),
        )?;
        Ok(Self {
            config,
            front,
            grid: None,
        })
    }

    /// Prepares a scan as a frame (cache it when a scan takes part in several queries).
    pub fn frame(&mut self, scan: &PolarScan) -> Result<Frame> {
        scan.validate(std::path::Path::new("<loop closure input>"))?;
        if !self.grid.as_ref().is_some_and(|g| g.fits(scan)) {
            let geometry = CartesianGeometry {
                resolution_m: self.config.resolution_m,
                width_px: self.config.width_px,
            };
            self.grid = Some(CartesianGrid::for_scan(
                geometry.cartesian_config(self.config.slant_height_m),
                scan,
            )?);
        }
        let grid = self.grid.as_ref().expect("grid just built");
        self.front.process(&grid.convert(scan))
    }

    /// Registers scan `b` into scan `a` at any rotation: `T_a_b`, verified (no motion
    /// compensation).
    pub fn register(&mut self, a: &PolarScan, b: &PolarScan) -> Result<Match> {
        let fa = self.frame(a)?;
        let fb = self.frame(b)?;
        self.register_frames(&fa, &fb, None)
    }

    /// As [`register`](Self::register) on prepared frames; with `sweeps` (how `a` and `b`
    /// were swept) the refinement compensates each scan's motion distortion, which otherwise
    /// biases a registration across a large relative rotation by a good part of the
    /// distance driven in one sweep.
    pub fn register_frames(
        &self,
        a: &Frame,
        b: &Frame,
        sweeps: Option<(&Sweep, &Sweep)>,
    ) -> Result<Match> {
        let (ka, kb) = (a.keypoints(), b.keypoints());
        if ka.len() < 3 || kb.len() < 3 || a.dim() != b.dim() {
            return Err(KeypointError::NoConsensus(format!(
                "too few keypoints ({} in a, {} in b) or descriptor lengths differ",
                ka.len(),
                kb.len()
            )));
        }
        // Candidate pairs by descriptor similarity.
        let k = self.config.candidates_per_point.min(ka.len());
        let pairs: Vec<SoftMatch> = (0..kb.len())
            .into_par_iter()
            .flat_map_iter(|i| {
                let di = kb.descriptor(i);
                let mut sims: Vec<(f32, usize)> = (0..ka.len())
                    .map(|j| (dot(di, ka.descriptor(j)), j))
                    .collect();
                sims.select_nth_unstable_by(k - 1, |x, y| y.0.total_cmp(&x.0));
                sims.truncate(k);
                sims.into_iter().map(move |(s, j)| SoftMatch {
                    source: kb.points[i],
                    destination: ka.points[j],
                    weight: (0.5 * (s as f64 + 1.0)) * (kb.scores[i] * ka.scores[j]) as f64,
                    spread_m: 0.0,
                })
            })
            .collect();
        let (yaw, t) = self.hough(&pairs);
        let coarse = Pose2::new(t, yaw);
        // Refine the coarse pose on the pairs that agree with it.
        let agree = 2.0 * self.config.translation_cell_m;
        let weights: Vec<f64> = pairs
            .iter()
            .map(|m| {
                if ((coarse * m.source) - m.destination).norm() < agree {
                    m.weight
                } else {
                    0.0
                }
            })
            .collect();
        let prior = weighted_kabsch(&pairs, &weights).unwrap_or(coarse);
        let motion = sweeps.map(|(sa, sb)| SweepMotion::Known {
            source: sb,
            destination: sa,
        });
        let reg = register_with_timing(b, a, &prior, &self.config.registration, motion)?;
        if !reg.accepted {
            return Err(KeypointError::NoConsensus(format!(
                "best candidate fails verification: {} inliers of {} matches, inlier weight {:.2}, residual {:.2} m (coarse yaw {:.1} deg)",
                reg.quality.inliers,
                reg.quality.matches,
                reg.quality.inlier_weight,
                reg.quality.residual_m,
                yaw.to_degrees()
            )));
        }
        Ok(Match {
            pose: reg.pose,
            covariance: reg.covariance,
            inlier_weight: reg.quality.inlier_weight,
            inliers: reg.quality.inliers,
            residual_m: reg.quality.residual_m,
            coarse_yaw: yaw,
        })
    }

    /// The (yaw, translation) with the most vote weight over all yaw steps.
    fn hough(&self, pairs: &[SoftMatch]) -> (f64, nalgebra::Vector2<f64>) {
        let cell = self.config.translation_cell_m;
        let extent = 2.0 * self.config.resolution_m * self.config.width_px as f64;
        let n = (extent / cell).ceil() as usize + 3;
        let half = (n / 2) as f64;
        let steps = (360.0 / self.config.yaw_step_deg).round().max(1.0) as usize;
        let best = (0..steps)
            .into_par_iter()
            .map_init(
                // per worker: the vote grid (all zero between steps) and the cells voted for
                || (vec![0.0f64; n * n], Vec::with_capacity(pairs.len())),
                |(grid, voted), s| {
                    let yaw = s as f64 * 2.0 * std::f64::consts::PI / steps as f64;
                    let rot = Rotation2::new(yaw);
                    voted.clear();
                    for m in pairs {
                        let t = m.destination.coords - rot * m.source.coords;
                        let (gx, gy) = (t.x / cell + half, t.y / cell + half);
                        if gx < 1.0 || gy < 1.0 || gx >= (n - 1) as f64 || gy >= (n - 1) as f64 {
                            continue;
                        }
                        let at = gx as usize * n + gy as usize;
                        grid[at] += m.weight;
                        voted.push(at);
                    }
                    // 3x3 box sum to tolerate cell boundaries and coarse yaw, at the cells
                    // with votes; of equal sums the first cell in raster order wins
                    let mut top = (0.0f64, 0usize, 0usize);
                    let mut top_at = None;
                    for &at in voted.iter() {
                        if grid[at] == 0.0 {
                            continue;
                        }
                        let (i, j) = (at / n, at % n);
                        let mut v = 0.0;
                        for di in 0..3 {
                            for dj in 0..3 {
                                v += grid[(i + di - 1) * n + j + dj - 1];
                            }
                        }
                        if v > top.0 || (v == top.0 && top_at.is_some_and(|t| at < t)) {
                            top = (v, i, j);
                            top_at = Some(at);
                        }
                    }
                    for &at in voted.iter() {
                        grid[at] = 0.0;
                    }
                    (top.0, yaw, top.1, top.2)
                },
            )
            .reduce(|| (0.0, 0.0, 0, 0), |x, y| if y.0 > x.0 { y } else { x });
        let t = nalgebra::Vector2::new(
            (best.2 as f64 + 0.5 - half) * cell,
            (best.3 as f64 + 0.5 - half) * cell,
        );
        (best.1, t)
    }
}

/// Registers scan `b` into scan `a` at any relative rotation with default settings:
/// `T_a_b` (pose of b in a), verified, or [`KeypointError::NoConsensus`].
pub fn register_any_rotation(a: &PolarScan, b: &PolarScan) -> Result<Match> {
    LoopCloser::new(LoopClosureConfig::default())?.register(a, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point2;
    use rand::{Rng, SeedableRng};

    /// The vote as first written: a fresh grid per yaw step, every cell scanned.
    fn reference_hough(closer: &LoopCloser, pairs: &[SoftMatch]) -> (f64, nalgebra::Vector2<f64>) {
        let cell = closer.config.translation_cell_m;
        let extent = 2.0 * closer.config.resolution_m * closer.config.width_px as f64;
        let n = (extent / cell).ceil() as usize + 3;
        let half = (n / 2) as f64;
        let steps = (360.0 / closer.config.yaw_step_deg).round().max(1.0) as usize;
        let mut best = (0.0, 0.0, 0, 0);
        for s in 0..steps {
            let yaw = s as f64 * 2.0 * std::f64::consts::PI / steps as f64;
            let rot = Rotation2::new(yaw);
            let mut grid = vec![0.0f64; n * n];
            for m in pairs {
                let t = m.destination.coords - rot * m.source.coords;
                let (gx, gy) = (t.x / cell + half, t.y / cell + half);
                if gx < 1.0 || gy < 1.0 || gx >= (n - 1) as f64 || gy >= (n - 1) as f64 {
                    continue;
                }
                grid[gx as usize * n + gy as usize] += m.weight;
            }
            let mut top = (0.0f64, 0usize, 0usize);
            for i in 1..n - 1 {
                for j in 1..n - 1 {
                    if grid[i * n + j] == 0.0 {
                        continue;
                    }
                    let mut v = 0.0;
                    for di in 0..3 {
                        for dj in 0..3 {
                            v += grid[(i + di - 1) * n + j + dj - 1];
                        }
                    }
                    if v > top.0 {
                        top = (v, i, j);
                    }
                }
            }
            if top.0 > best.0 {
                best = (top.0, yaw, top.1, top.2);
            }
        }
        let t = nalgebra::Vector2::new(
            (best.2 as f64 + 0.5 - half) * cell,
            (best.3 as f64 + 0.5 - half) * cell,
        );
        (best.1, t)
    }

    #[test]
    fn hough_vote_equals_the_full_grid_scan() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(21);
        let closer = LoopCloser::new(LoopClosureConfig {
            resolution_m: 0.5,
            width_px: 201,
            ..LoopClosureConfig::default()
        })
        .unwrap();
        let truth = Pose2::new(nalgebra::Vector2::new(6.0, -3.5), 1.3);
        for case in 0..4 {
            // inliers of one pose, outliers anywhere (some off the grid), equal weights too
            let pairs: Vec<SoftMatch> = (0..400)
                .map(|k| {
                    let source =
                        Point2::new(rng.gen_range(-50.0..50.0), rng.gen_range(-50.0..50.0));
                    let destination = if k % 3 == 0 {
                        truth * source
                    } else {
                        Point2::new(rng.gen_range(-150.0..150.0), rng.gen_range(-150.0..150.0))
                    };
                    SoftMatch {
                        source,
                        destination,
                        weight: if case == 0 {
                            0.5
                        } else {
                            rng.gen_range(0.0..1.0)
                        },
                        spread_m: 0.0,
                    }
                })
                .collect();
            let (yaw, t) = closer.hough(&pairs);
            let (ref_yaw, ref_t) = reference_hough(&closer, &pairs);
            assert_eq!(
                (yaw.to_bits(), t.x.to_bits(), t.y.to_bits()),
                (ref_yaw.to_bits(), ref_t.x.to_bits(), ref_t.y.to_bits()),
                "case {case}"
            );
            assert!((yaw - 1.3).abs() < 0.02, "case {case}: yaw {yaw}");
        }
    }
}
