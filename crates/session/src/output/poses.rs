//! Trajectory files: the optimised trajectory as a gt-format relative CSV, KITTI and TUM.

use std::fmt::Write as _;
use std::path::Path;

use radar_io::{polar::write_atomically, RelativePose, StampedPose};

/// The trajectory as consecutive relative poses `T_{k-1,k} = inv(T_0_{k-1}) * T_0_k` in the
/// gt convention (source = later scan), without covariance.
pub fn relative_poses(trajectory: &[StampedPose]) -> Vec<RelativePose> {
    trajectory
        .windows(2)
        .map(|w| RelativePose {
            source_timestamp: w[1].timestamp,
            destination_timestamp: w[0].timestamp,
            source_radar_timestamp: w[1].radar_timestamp,
            destination_radar_timestamp: w[0].radar_timestamp,
            pose: w[0].pose.inverse() * w[1].pose,
            covariance: None,
        })
        .collect()
}

/// KITTI odometry format: one row per scan, the 3x4 matrix `[R | t]` of `T_0_k` row-major,
/// the planar pose embedded with z = 0 and rotation about the z axis (our z points down).
pub fn kitti_text(trajectory: &[StampedPose]) -> String {
    let mut s = String::with_capacity(trajectory.len() * 120);
    for p in trajectory {
        let [x, y, yaw] = radar_io::pose_to_xyyaw(&p.pose);
        let (sn, c) = yaw.sin_cos();
        let _ = writeln!(
            s,
            "{c:.9e} {:.9e} 0 {x:.9e} {sn:.9e} {c:.9e} 0 {y:.9e} 0 0 1 0",
            -sn
        );
    }
    s
}

/// TUM RGB-D format: `timestamp tx ty tz qx qy qz qw` per scan, timestamp = scan mid-time
/// in seconds, the rotation as a quaternion about z.
pub fn tum_text(trajectory: &[StampedPose]) -> String {
    let mut s = String::with_capacity(trajectory.len() * 100);
    for p in trajectory {
        let [x, y, yaw] = radar_io::pose_to_xyyaw(&p.pose);
        let t = p.timestamp as f64 * 1e-6;
        let (qz, qw) = (yaw * 0.5).sin_cos();
        let _ = writeln!(s, "{t:.6} {x:.9} {y:.9} 0 0 0 {qz:.9} {qw:.9}");
    }
    s
}

/// Writes `poses.csv` (gt format), `poses_kitti.txt` and `poses_tum.txt` atomically.
pub fn write_trajectory_files(dir: &Path, trajectory: &[StampedPose]) -> anyhow::Result<()> {
    radar_io::gt::write_odometry_csv(dir.join("poses.csv"), &relative_poses(trajectory), false)?;
    write_atomically(
        &dir.join("poses_kitti.txt"),
        kitti_text(trajectory).as_bytes(),
    )?;
    write_atomically(&dir.join("poses_tum.txt"), tum_text(trajectory).as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_io::pose_from_xyyaw;

    fn traj() -> Vec<StampedPose> {
        [(0.0, 0.0, 0.0), (1.0, 0.5, 0.3), (2.0, 1.5, 1.0)]
            .iter()
            .enumerate()
            .map(|(i, &(x, y, yaw))| StampedPose {
                radar_timestamp: 1_000_000 + i as i64 * 250_000,
                timestamp: 1_125_000 + i as i64 * 250_000,
                pose: pose_from_xyyaw(x, y, yaw),
                covariance: None,
            })
            .collect()
    }

    #[test]
    fn relative_poses_chain_back_to_the_trajectory() {
        let t = traj();
        let rel = relative_poses(&t);
        let back = radar_io::compose(&rel);
        for (a, b) in back.iter().zip(&t) {
            assert!((a.translation.vector - b.pose.translation.vector).norm() < 1e-12);
            assert!((a.rotation.angle() - b.pose.rotation.angle()).abs() < 1e-12);
        }
        assert_eq!(rel[0].source_radar_timestamp, 1_250_000);
        assert_eq!(rel[0].destination_radar_timestamp, 1_000_000);
    }

    #[test]
    fn kitti_and_tum_rows() {
        let t = traj();
        let kitti = kitti_text(&t);
        let row: Vec<f64> = kitti
            .lines()
            .nth(1)
            .unwrap()
            .split(' ')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(row.len(), 12);
        assert!((row[0] - 0.3f64.cos()).abs() < 1e-9 && (row[4] - 0.3f64.sin()).abs() < 1e-9);
        assert!((row[1] + 0.3f64.sin()).abs() < 1e-9);
        assert!((row[3] - 1.0).abs() < 1e-9 && (row[7] - 0.5).abs() < 1e-9);
        let tum: Vec<f64> = tum_text(&t)
            .lines()
            .nth(2)
            .unwrap()
            .split(' ')
            .map(|v| v.parse().unwrap())
            .collect();
        assert!((tum[0] - 1.625).abs() < 1e-9);
        assert!((tum[6] - 0.5f64.sin()).abs() < 1e-9 && (tum[7] - 0.5f64.cos()).abs() < 1e-9);
    }
}
