//! Mode selection in the correlation volume: when traffic puts a second peak into the volume
//! (a vehicle correlating with itself where it moved, not where the world did), the pose is
//! the soft-argmax around one chosen mode, not the average across modes.
//!
//! The modes are the strongest cells at least [`ModeSelectionConfig::separation_m`] apart.
//! Each is scored by its log softmax weight `beta * C` plus the log of a Gaussian motion prior
//! (the constant-velocity prediction); the best one is chosen, and the pose and covariance
//! are the softmax moments of the cells within [`ModeSelectionConfig::radius_m`] /
//! [`ModeSelectionConfig::radius_deg`] of it. The covariance keeps the other modes' share:
//! each adds its relative weight at `beta_cov` times the outer product of its offset, so an
//! ambiguous volume says so.

use nalgebra::{Matrix3, Vector3};
use radar_io::Pose2;
use serde::{Deserialize, Serialize};

use crate::error::{require_positive, OdomError};
use crate::volume::{CorrelationVolume, VolumeWindow};

/// Settings of mode selection (TOML section `[matcher.mode_selection]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModeSelectionConfig {
    /// Whether to select a mode (default false: the softmax over the whole volume).
    pub enabled: bool,
    /// Peaks closer than this in translation are one mode, metres (default 2.0).
    pub separation_m: f64,
    /// The chosen mode's cells: within this translation of its peak, metres (default 1.5).
    pub radius_m: f64,
    /// ... and this yaw, degrees (default 2.0).
    pub radius_deg: f64,
    /// Standard deviation of the motion prior in translation when scoring modes, metres
    /// (default 0.5; a constant-velocity prediction is off by ~0.1 m at 1.5 m/s^2).
    pub prior_std_m: f64,
    /// ... in yaw, degrees (default 1.0).
    pub prior_std_deg: f64,
    /// How many modes are compared at most (default 4).
    pub max_modes: usize,
}

impl Default for ModeSelectionConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            separation_m: 2.0,
            radius_m: 1.5,
            radius_deg: 2.0,
            prior_std_m: 0.5,
            prior_std_deg: 1.0,
            max_modes: 4,
        }
    }
}

impl ModeSelectionConfig {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(&self) -> Result<(), OdomError> {
        require_positive(&[
            (self.separation_m, "mode_selection.separation_m"),
            (self.radius_m, "mode_selection.radius_m"),
            (self.radius_deg, "mode_selection.radius_deg"),
            (self.prior_std_m, "mode_selection.prior_std_m"),
            (self.prior_std_deg, "mode_selection.prior_std_deg"),
        ])?;
        if self.max_modes == 0 {
            return Err(OdomError::Config(
                "mode_selection.max_modes must be >= 1".into(),
            ));
        }
        Ok(())
    }
}

/// A peak of the volume: its correlation and pose `(x, y, yaw)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mode {
    /// Normalised correlation at the peak.
    pub ncc: f32,
    /// `(x, y, yaw)` of the peak cell, metres and radians.
    pub pose: Vector3<f64>,
}

/// The outcome of [`select_mode`].
#[derive(Debug, Clone, PartialEq)]
pub struct ModeChoice {
    /// The modes found, strongest first.
    pub modes: Vec<Mode>,
    /// Index of the chosen one in `modes`.
    pub chosen: usize,
    /// The cells the pose and covariance are taken over.
    pub window: VolumeWindow,
}

impl ModeChoice {
    /// The covariance share of the modes not chosen, at temperature `beta_cov`:
    /// `sum_j pi_j d_j d_j^T` with `d_j` the offset of mode j from `centre` and `pi_j` its
    /// peak weight relative to the chosen one's, normalised over all modes.
    pub fn ambiguity(&self, beta_cov: f64, centre: &Vector3<f64>) -> Matrix3<f64> {
        let c = self.modes[self.chosen].ncc as f64;
        let weights: Vec<f64> = self
            .modes
            .iter()
            .map(|m| (beta_cov * (m.ncc as f64 - c)).min(50.0).exp())
            .collect();
        let total: f64 = weights.iter().sum();
        let mut s = Matrix3::zeros();
        for (j, (m, w)) in self.modes.iter().zip(&weights).enumerate() {
            if j != self.chosen {
                let d = m.pose - centre;
                s += (w / total) * d * d.transpose();
            }
        }
        s
    }
}

/// Finds the modes of `volume` and chooses one (see the module docs); `prior` is the
/// predicted pose, `beta` the pose temperature. `None` when no plane was evaluated.
pub fn select_mode(
    volume: &CorrelationVolume,
    config: &ModeSelectionConfig,
    beta: f64,
    prior: Option<&Pose2>,
) -> Option<ModeChoice> {
    let sep_px = (config.separation_m / volume.resolution_m()).max(1.0);
    let mut peaks = volume.plane_peaks(sep_px);
    peaks.sort_by(|a, b| b.ncc.total_cmp(&a.ncc));
    let mut modes: Vec<Mode> = Vec::new();
    for p in peaks {
        let far = modes.iter().all(|m| {
            let d = (m.pose.x - p.pose.x).hypot(m.pose.y - p.pose.y);
            d >= config.separation_m
        });
        if far {
            modes.push(p);
            if modes.len() == config.max_modes {
                break;
            }
        }
    }
    if modes.is_empty() {
        return None;
    }
    let score = |m: &Mode| {
        let mut s = beta * m.ncc as f64;
        if let Some(p) = prior {
            let dx = m.pose.x - p.translation.x;
            let dy = m.pose.y - p.translation.y;
            let dth = m.pose.z - p.rotation.angle();
            let sm = config.prior_std_m;
            let sr = config.prior_std_deg.to_radians();
            s -= 0.5 * ((dx * dx + dy * dy) / (sm * sm) + dth * dth / (sr * sr));
        }
        s
    };
    let chosen = (0..modes.len())
        .max_by(|&a, &b| score(&modes[a]).total_cmp(&score(&modes[b])))
        .unwrap_or(0);
    let window = VolumeWindow {
        centre: modes[chosen].pose,
        radius_m: config.radius_m,
        radius_rad: config.radius_deg.to_radians(),
    };
    Some(ModeChoice {
        modes,
        chosen,
        window,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::Vector2;
    use rayon::prelude::*;

    /// A 3-plane volume on a 64 x 64 grid at 0.5 m/px with two Gaussian peaks in the middle
    /// plane: the world's at (6, 0.5) m and a stronger one at (0, 3) m (a car alongside).
    pub(crate) fn two_peaks(world: f32, car: f32) -> CorrelationVolume {
        let n = 64;
        let mut v = CorrelationVolume::new(n, 0.5, vec![-0.01, 0.0, 0.01]);
        v.begin();
        let planes: Vec<usize> = v
            .planes_mut()
            .map(|(k, (plane, (max, argmax)))| {
                let fall = if k == 1 { 0.0 } else { 0.02 };
                for (i, c) in plane.iter_mut().enumerate() {
                    let d = |a: usize| {
                        if a < n / 2 {
                            a as f64
                        } else {
                            a as f64 - n as f64
                        }
                    };
                    let (x, y) = (-d(i / n) * 0.5, d(i % n) * 0.5);
                    let g = |cx: f64, cy: f64| {
                        (-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * 0.6f64.powi(2))).exp()
                    };
                    *c = (world as f64 * g(6.0, 0.5) + car as f64 * g(0.0, 3.0)) as f32 - fall;
                }
                let (a, m) =
                    plane
                        .iter()
                        .enumerate()
                        .fold(
                            (0, f32::NEG_INFINITY),
                            |acc, (i, &c)| {
                                if c > acc.1 {
                                    (i, c)
                                } else {
                                    acc
                                }
                            },
                        );
                *max = m;
                *argmax = a as u32;
                k
            })
            .collect();
        for k in planes {
            v.mark_evaluated(k);
        }
        v
    }

    #[test]
    fn the_mode_near_the_prior_is_chosen_and_the_covariance_says_it_was_ambiguous() {
        let v = two_peaks(0.30, 0.31);
        let beta = 400.0;
        let config = ModeSelectionConfig {
            enabled: true,
            ..Default::default()
        };
        // the plain soft-argmax lands between or on the car's peak
        let all = v.softmax_moments(beta, None).unwrap();
        assert!(all.mean.x < 3.0, "whole-volume soft-argmax {:?}", all.mean);
        let prior = Pose2::new(Vector2::new(5.8, 0.4), 0.0);
        let choice = select_mode(&v, &config, beta, Some(&prior)).unwrap();
        assert_eq!(choice.modes.len(), 2, "{:?}", choice.modes);
        let m = v
            .softmax_moments_within(beta, None, Some(&choice.window))
            .unwrap();
        assert!(
            (m.mean.x - 6.0).abs() < 0.1 && (m.mean.y - 0.5).abs() < 0.1,
            "{:?}",
            m.mean
        );
        assert!(m.mean.z.abs() < 1e-6);
        // comparable peaks: the other mode's share is large in the covariance
        let amb = choice.ambiguity(200.0, &m.mean);
        assert!(amb[(0, 0)] > 5.0, "{amb}");
        // without a prior the strongest mode wins
        let blind = select_mode(&v, &config, beta, None).unwrap();
        assert_eq!(blind.modes[blind.chosen].pose.x, 0.0);
        // a clearly weaker second peak adds next to nothing
        let v = two_peaks(0.30, 0.15);
        let choice = select_mode(&v, &config, beta, Some(&prior)).unwrap();
        let amb = choice.ambiguity(200.0, &choice.modes[choice.chosen].pose);
        assert!(amb.norm() < 1e-6, "{amb}");
    }
}
