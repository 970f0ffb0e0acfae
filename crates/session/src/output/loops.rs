//! `loop_closures.csv`: every loop-closure candidate that was registered, accepted or not.

use std::fmt::Write as _;
use std::path::Path;

use radar_slam::{LoopClosure, Rejection};

/// The CSV header of `loop_closures.csv`.
pub const HEADER: &str = "query_radar_timestamp,match_radar_timestamp,query_frame,match_frame,\
query_keyframe,match_keyframe,x,y,yaw,similarity,inlier_weight,residual_m,status,\
odometry_x,odometry_y,odometry_yaw,path_between_m";

fn status(r: Option<Rejection>) -> &'static str {
    match r {
        None => "accepted",
        Some(Rejection::Geometry) => "rejected_geometry",
        Some(Rejection::Distance) => "rejected_distance",
        Some(Rejection::Consistency) => "rejected_consistency",
    }
}

/// The file's text: accepted closures, then rejected candidates. `x, y, yaw` is
/// `T_match_query` (metres, radians) as registered; `odometry_x, odometry_y, odometry_yaw` the
/// same pose as dead-reckoned odometry predicts it, `path_between_m` the odometry path between
/// the two keyframes (how far and after how long a closure corrects the odometry).
pub fn text(accepted: &[LoopClosure], rejected: &[(LoopClosure, Rejection)]) -> String {
    let mut s = String::from(HEADER);
    s.push('\n');
    let rows = accepted
        .iter()
        .map(|c| (c, None))
        .chain(rejected.iter().map(|(c, r)| (c, Some(*r))));
    for (c, r) in rows {
        let [x, y, yaw] = radar_io::pose_to_xyyaw(&c.pose);
        let [ox, oy, oyaw] = radar_io::pose_to_xyyaw(&c.odometry_prediction);
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{x:.6},{y:.6},{yaw:.8},{:.5},{:.3},{:.4},{},{ox:.3},{oy:.3},{oyaw:.6},{:.1}",
            c.query_radar_timestamp,
            c.match_radar_timestamp,
            c.query_frame,
            c.match_frame,
            c.query_keyframe,
            c.match_keyframe,
            c.similarity,
            c.inlier_weight,
            c.residual_m,
            status(r),
            c.path_between_m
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

#[cfg(test)]
mod tests {
    use super::*;
    use radar_io::pose_from_xyyaw;

    #[test]
    fn rows_carry_the_registration_and_the_odometry_prediction() {
        let c = LoopClosure {
            query_keyframe: 40,
            match_keyframe: 2,
            query_frame: 160,
            match_frame: 8,
            query_radar_timestamp: 2_000,
            match_radar_timestamp: 1_000,
            pose: pose_from_xyyaw(1.5, -0.25, 0.1),
            covariance: nalgebra::Matrix3::identity(),
            similarity: 0.98,
            inlier_weight: 0.9,
            residual_m: 0.2,
            odometry_prediction: pose_from_xyyaw(4.0, 3.0, -0.5),
            path_between_m: 152.04,
        };
        let text = text(
            std::slice::from_ref(&c),
            &[(c.clone(), Rejection::Geometry)],
        );
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        let columns = HEADER.split(',').count();
        for line in &lines[1..] {
            assert_eq!(line.split(',').count(), columns, "{line}");
        }
        assert!(
            lines[1].contains(",accepted,4.000,3.000,-0.500000,152.0"),
            "{}",
            lines[1]
        );
        assert!(lines[2].contains(",rejected_geometry,"), "{}", lines[2]);
        assert!(lines[1].starts_with("2000,1000,160,8,40,2,1.500000,-0.250000,0.10000000,"));
    }
}
