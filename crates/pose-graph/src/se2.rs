//! SE(2) helpers: the (x, y, yaw) vector form and the g2o / GTSAM error maps.

use nalgebra::{Isometry2, Vector3};

/// A 2D rigid transform `T_a_b` (pose of frame b in frame a), metres and radians.
pub type Pose2 = Isometry2<f64>;

/// Wraps an angle to `(-pi, pi]` (radians).
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut w = a % two_pi;
    if w > std::f64::consts::PI {
        w -= two_pi;
    } else if w <= -std::f64::consts::PI {
        w += two_pi;
    }
    w
}

/// `t2v`: the pose as `(x, y, yaw)` (metres, metres, radians in `(-pi, pi]`).
pub fn pose_to_vector(p: &Pose2) -> Vector3<f64> {
    Vector3::new(p.translation.x, p.translation.y, p.rotation.angle())
}

/// `v2t`: a pose from `(x, y, yaw)` (metres, metres, radians).
pub fn pose_from_vector(v: &Vector3<f64>) -> Pose2 {
    Isometry2::new(nalgebra::Vector2::new(v.x, v.y), v.z)
}

/// GTSAM's `Pose2::Logmap`: the twist `(v_x, v_y, omega)` whose exponential is `p`.
pub fn logmap(p: &Pose2) -> Vector3<f64> {
    let w = p.rotation.angle();
    let (a, _) = logmap_coefficients(w);
    let (tx, ty) = (p.translation.x, p.translation.y);
    Vector3::new(a * tx + 0.5 * w * ty, -0.5 * w * tx + a * ty, w)
}

/// `alpha(w) = (w / 2) cot(w / 2)` and its derivative, the coefficients of `V(w)^-1`
/// in the SE(2) logarithm: `V^-1 = [[alpha, w/2], [-w/2, alpha]]`.
pub(crate) fn logmap_coefficients(w: f64) -> (f64, f64) {
    if w.abs() < 1e-4 {
        let w2 = w * w;
        (1.0 - w2 / 12.0 - w2 * w2 / 720.0, -w / 6.0 - w2 * w / 180.0)
    } else {
        let h = 0.5 * w;
        let (s, c) = h.sin_cos();
        let cot = c / s;
        (h * cot, 0.5 * cot - 0.25 * w / (s * s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_range() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap_angle(7.0) - (7.0 - std::f64::consts::TAU)).abs() < 1e-12);
    }

    #[test]
    fn logmap_inverts_expmap() {
        // exp of twist (vx, vy, w): t = V(w) v with V = [[s/w, -(1-c)/w], [(1-c)/w, s/w]].
        for &(vx, vy, w) in &[(1.0, 2.0, 0.3), (-0.5, 0.2, 2.5), (0.3, 0.1, 1e-6)] {
            let (s, c) = f64::sin_cos(w);
            let (a, b) = if w.abs() < 1e-9 {
                (1.0, 0.0)
            } else {
                (s / w, (1.0 - c) / w)
            };
            let t = nalgebra::Vector2::new(a * vx - b * vy, b * vx + a * vy);
            let p = Isometry2::new(t, w);
            let v = logmap(&p);
            assert!((v - Vector3::new(vx, vy, w)).norm() < 1e-9, "{v:?}");
        }
    }

    #[test]
    fn logmap_coefficient_derivative() {
        for &w in &[0.7, -1.9, 3e-5, 0.01] {
            let h = 1e-6;
            let num = (logmap_coefficients(w + h).0 - logmap_coefficients(w - h).0) / (2.0 * h);
            assert!((num - logmap_coefficients(w).1).abs() < 1e-7, "{w}");
        }
    }
}
