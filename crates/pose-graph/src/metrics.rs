//! Trajectory comparison used to judge solutions (e.g. robust vs clean).

use crate::se2::Pose2;

/// RMSE (metres) of positions after the SE(2) alignment (rotation + translation, no scale)
/// of `estimate` onto `reference` that minimises it. Compares the first `min(len)` poses;
/// 0 for empty input.
pub fn aligned_position_rmse(reference: &[Pose2], estimate: &[Pose2]) -> f64 {
    let n = reference.len().min(estimate.len());
    if n == 0 {
        return 0.0;
    }
    let mean = |p: &[Pose2]| {
        p[..n]
            .iter()
            .fold(nalgebra::Vector2::zeros(), |a, x| a + x.translation.vector)
            / n as f64
    };
    let (mr, me) = (mean(reference), mean(estimate));
    let (mut dot, mut cross) = (0.0, 0.0);
    for (r, e) in reference[..n].iter().zip(&estimate[..n]) {
        let q = r.translation.vector - mr;
        let p = e.translation.vector - me;
        dot += p.x * q.x + p.y * q.y;
        cross += p.x * q.y - p.y * q.x;
    }
    let rot = nalgebra::Rotation2::new(cross.atan2(dot));
    let sum: f64 = reference[..n]
        .iter()
        .zip(&estimate[..n])
        .map(|(r, e)| {
            (rot * (e.translation.vector - me) - (r.translation.vector - mr)).norm_squared()
        })
        .sum();
    (sum / n as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_removes_rigid_motion() {
        let a: Vec<Pose2> = (0..20)
            .map(|k| Pose2::new(nalgebra::Vector2::new(k as f64, (k * k) as f64 * 0.1), 0.0))
            .collect();
        let t = Pose2::new(nalgebra::Vector2::new(3.0, -2.0), 0.7);
        let b: Vec<Pose2> = a.iter().map(|p| t * p).collect();
        assert!(aligned_position_rmse(&a, &b) < 1e-9);
        let mut c = b.clone();
        c[3].translation.vector.x += 1.0;
        let r = aligned_position_rmse(&a, &c);
        assert!(r > 0.1 && r < 0.25, "{r}");
    }
}
