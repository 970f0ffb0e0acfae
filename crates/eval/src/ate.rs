//! Absolute trajectory error after a rigid SE(2) alignment (rotation + translation, no scale).

use nalgebra::Vector2;
use radar_io::Pose2;
use serde::Serialize;

use crate::error::{EvalError, Result};
use crate::geometry::{check_finite, check_same_len, wrap_angle, xyyaw};
use crate::stats::Summary;

/// ATE of one trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AteReport {
    /// Number of poses compared.
    pub frames: usize,
    /// Position errors after alignment, metres (`rmse` is the ATE).
    pub translation_m: Summary,
    /// Heading errors after alignment, degrees (absolute values).
    pub rotation_deg: Summary,
    /// The alignment `T_gt_est` applied to the estimate, as (x m, y m, yaw rad).
    pub alignment_xyyaw: [f64; 3],
}

/// The rigid transform `T` minimising `sum |p_gt_i - T * p_est_i|^2` over positions
/// (closed form: centroids, then the rotation from the 2x2 cross-covariance). Returns the
/// identity rotation when the positions carry no rotational information (all equal).
pub fn align_se2(gt: &[Vector2<f64>], est: &[Vector2<f64>]) -> Result<Pose2> {
    check_same_len(gt, est, "positions")?;
    if gt.is_empty() {
        return Err(EvalError::TooFew {
            what: "SE(2) alignment",
            needed: 1,
            got: 0,
        });
    }
    let n = gt.len() as f64;
    let mean_gt = gt.iter().sum::<Vector2<f64>>() / n;
    let mean_est = est.iter().sum::<Vector2<f64>>() / n;
    let (mut dot, mut cross) = (0.0, 0.0);
    for (g, e) in gt.iter().zip(est) {
        let (g, e) = (g - mean_gt, e - mean_est);
        dot += e.x * g.x + e.y * g.y;
        cross += e.x * g.y - e.y * g.x;
    }
    let angle = if dot == 0.0 && cross == 0.0 {
        0.0
    } else {
        cross.atan2(dot)
    };
    let rotation = nalgebra::UnitComplex::new(angle);
    let translation = mean_gt - rotation * mean_est;
    Ok(Pose2::from_parts(translation.into(), rotation))
}

/// ATE between absolute poses of the same frames: the estimate is aligned to the ground
/// truth by [`align_se2`] on positions, then position and heading errors are summarised.
pub fn ate(gt: &[Pose2], est: &[Pose2]) -> Result<AteReport> {
    check_same_len(gt, est, "poses")?;
    check_finite(gt, "ground-truth pose")?;
    check_finite(est, "estimated pose")?;
    let positions = |poses: &[Pose2]| -> Vec<Vector2<f64>> {
        poses.iter().map(|p| p.translation.vector).collect()
    };
    let alignment = align_se2(&positions(gt), &positions(est))?;
    let mut translation = Vec::with_capacity(gt.len());
    let mut rotation = Vec::with_capacity(gt.len());
    for (g, e) in gt.iter().zip(est) {
        let aligned = alignment * e;
        translation.push((g.translation.vector - aligned.translation.vector).norm());
        rotation.push(
            wrap_angle(g.rotation.angle() - aligned.rotation.angle())
                .abs()
                .to_degrees(),
        );
    }
    // both non-empty: align_se2 refused an empty input
    let summary = |v: &[f64]| Summary::of(v).expect("non-empty");
    Ok(AteReport {
        frames: gt.len(),
        translation_m: summary(&translation),
        rotation_deg: summary(&rotation),
        alignment_xyyaw: xyyaw(&alignment),
    })
}
