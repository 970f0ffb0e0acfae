//! Per-frame (relative pose) errors between consecutive frames.

use radar_io::Pose2;
use serde::Serialize;

use crate::error::Result;
use crate::geometry::{check_finite, check_same_len, wrap_angle, xyyaw};
use crate::stats::Summary;

/// The error of one relative pose `T_{k-1,k}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameError {
    /// Parameter difference estimate - ground truth of (x m, y m, yaw rad), yaw wrapped
    /// into (-pi, pi]: the quantity the CSV covariance describes.
    pub delta_xyyaw: [f64; 3],
    /// `|t_E|` of `E = inv(est) * gt`, metres.
    pub translation_m: f64,
    /// `|angle(R_E)|`, radians.
    pub rotation_rad: f64,
}

/// The error of each relative pose (`gt[k]` and `est[k]` are the same pair of frames).
pub fn frame_errors(gt: &[Pose2], est: &[Pose2]) -> Result<Vec<FrameError>> {
    check_same_len(gt, est, "relative poses")?;
    check_finite(gt, "ground-truth relative pose")?;
    check_finite(est, "estimated relative pose")?;
    Ok(gt
        .iter()
        .zip(est)
        .map(|(g, e)| {
            let (g3, e3) = (xyyaw(g), xyyaw(e));
            let error = e.inverse() * g;
            FrameError {
                delta_xyyaw: [e3[0] - g3[0], e3[1] - g3[1], wrap_angle(e3[2] - g3[2])],
                translation_m: error.translation.vector.norm(),
                rotation_rad: error.rotation.angle().abs(),
            }
        })
        .collect())
}

/// Summary of per-frame errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RpeReport {
    /// Number of relative poses.
    pub frames: usize,
    /// `|t_E|` per frame, metres (`None` without frames).
    pub translation_m: Option<Summary>,
    /// `|angle(R_E)|` per frame, degrees.
    pub rotation_deg: Option<Summary>,
    /// |x error| per frame (forward), metres.
    pub x_m: Option<Summary>,
    /// |y error| per frame (right), metres.
    pub y_m: Option<Summary>,
}

/// Summarises [`frame_errors`] of relative poses.
pub fn rpe(gt: &[Pose2], est: &[Pose2]) -> Result<RpeReport> {
    let errors = frame_errors(gt, est)?;
    Ok(summarise_frame_errors(&errors))
}

/// Summary of already computed per-frame errors.
pub fn summarise_frame_errors(errors: &[FrameError]) -> RpeReport {
    let pick = |f: &dyn Fn(&FrameError) -> f64| -> Option<Summary> {
        Summary::of(&errors.iter().map(f).collect::<Vec<_>>())
    };
    RpeReport {
        frames: errors.len(),
        translation_m: pick(&|e| e.translation_m),
        rotation_deg: pick(&|e| e.rotation_rad.to_degrees()),
        x_m: pick(&|e| e.delta_xyyaw[0].abs()),
        y_m: pick(&|e| e.delta_xyyaw[1].abs()),
    }
}
