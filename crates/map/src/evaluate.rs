//! Localisation accuracy against ground truth in another frame (e.g. the simulator's world
//! frame of `gt/world_poses.csv`).

use radar_io::{Pose2, TimestampUs};
use serde::Serialize;

use crate::localise::MapPose;

/// How a localisation run did against ground truth.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LocalisationMetrics {
    /// Scans evaluated (with ground truth).
    pub scans: usize,
    /// Scans reported localised.
    pub localised: usize,
    /// `localised / scans`.
    pub localised_share: f64,
    /// Index of the first localised scan (`None`: never localised).
    pub first_fix_frame: Option<usize>,
    /// Localised scans whose position error exceeds the false-fix distance: a wrong place
    /// accepted (or kept).
    pub false_fixes: usize,
    /// Position error of localised scans, metres: median.
    pub position_error_median_m: f64,
    /// ... 95th percentile.
    pub position_error_p95_m: f64,
    /// ... largest.
    pub position_error_max_m: f64,
    /// Yaw error of localised scans, degrees: median.
    pub yaw_error_median_deg: f64,
    /// ... 95th percentile.
    pub yaw_error_p95_deg: f64,
}

/// Compares map-frame poses with ground truth `T_gt_scan` (matched by radar timestamp) given
/// the map frame's pose `T_gt_map` in the ground-truth frame. A localised scan farther than
/// `false_fix_m` from the truth counts as a false fix.
pub fn evaluate(
    poses: &[MapPose],
    ground_truth: &[(TimestampUs, Pose2)],
    t_gt_map: &Pose2,
    false_fix_m: f64,
) -> LocalisationMetrics {
    let gt: std::collections::HashMap<TimestampUs, Pose2> = ground_truth.iter().copied().collect();
    let mut m = LocalisationMetrics::default();
    let mut pos = Vec::new();
    let mut yaw = Vec::new();
    for p in poses {
        let Some(truth) = gt.get(&p.radar_timestamp) else {
            continue;
        };
        m.scans += 1;
        let (true, Some(est)) = (p.localised, p.pose) else {
            continue;
        };
        m.localised += 1;
        m.first_fix_frame.get_or_insert(p.frame);
        let e = truth.inverse() * (t_gt_map * est);
        let d = e.translation.vector.norm();
        if d > false_fix_m {
            m.false_fixes += 1;
        }
        pos.push(d);
        yaw.push(e.rotation.angle().abs().to_degrees());
    }
    m.localised_share = m.localised as f64 / m.scans.max(1) as f64;
    let pct = |v: &mut Vec<f64>, q: f64| -> f64 {
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize]
    };
    m.position_error_median_m = pct(&mut pos, 0.5);
    m.position_error_p95_m = pct(&mut pos, 0.95);
    m.position_error_max_m = pct(&mut pos, 1.0);
    m.yaw_error_median_deg = pct(&mut yaw, 0.5);
    m.yaw_error_p95_deg = pct(&mut yaw, 0.95);
    m
}
