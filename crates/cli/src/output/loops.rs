//! `loop_closures.csv`: every loop-closure candidate that was registered, accepted or not.

use std::fmt::Write as _;
use std::path::Path;

use radar_slam::{LoopClosure, Rejection};

/// The CSV header of `loop_closures.csv`.
pub const HEADER: &str = "query_radar_timestamp,match_radar_timestamp,query_frame,match_frame,\
query_keyframe,match_keyframe,x,y,yaw,similarity,inlier_weight,residual_m,status";

fn status(r: Option<Rejection>) -> &'static str {
    match r {
        None => "accepted",
        Some(Rejection::Geometry) => "rejected_geometry",
        Some(Rejection::Distance) => "rejected_distance",
        Some(Rejection::Consistency) => "rejected_consistency",
    }
}

/// The file's text: accepted closures, then rejected candidates. `x, y, yaw` is
/// `T_match_query` (metres, radians).
pub fn text(accepted: &[LoopClosure], rejected: &[(LoopClosure, Rejection)]) -> String {
    let mut s = String::from(HEADER);
    s.push('\n');
    let rows = accepted
        .iter()
        .map(|c| (c, None))
        .chain(rejected.iter().map(|(c, r)| (c, Some(*r))));
    for (c, r) in rows {
        let [x, y, yaw] = radar_io::pose_to_xyyaw(&c.pose);
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{x:.6},{y:.6},{yaw:.8},{:.5},{:.3},{:.4},{}",
            c.query_radar_timestamp,
            c.match_radar_timestamp,
            c.query_frame,
            c.match_frame,
            c.query_keyframe,
            c.match_keyframe,
            c.similarity,
            c.inlier_weight,
            c.residual_m,
            status(r)
        );
    }
    s
}

/// Writes `loop_closures.csv` atomically.
pub fn write(
    path: &Path,
    accepted: &[LoopClosure],
    rejected: &[(LoopClosure, Rejection)],
) -> anyhow::Result<()> {
    radar_io::polar::write_atomically(path, text(accepted, rejected).as_bytes())?;
    Ok(())
}
