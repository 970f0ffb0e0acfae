//! Chaining relative poses together with their covariances.
//!
//! Covariances are over the (x, y, yaw) parameters of a relative pose `T_{a,b}`, metres and
//! radians, as written in the gt-format CSV (DESIGN.md section 2).

use nalgebra::Matrix3;
use radar_io::Pose2;

/// `T_a_c = T_a_b * T_b_c` with first-order propagation of the (x, y, yaw) covariances of the
/// two independent factors: `cov = J_1 cov_ab J_1^T + J_2 cov_bc J_2^T`.
pub fn compose_with_covariance(
    a_b: &Pose2,
    cov_ab: &Matrix3<f64>,
    b_c: &Pose2,
    cov_bc: &Matrix3<f64>,
) -> (Pose2, Matrix3<f64>) {
    let rotated = a_b.rotation * b_c.translation.vector;
    // d(t_ac, yaw_ac) / d(x_ab, y_ab, yaw_ab)
    let j1 = Matrix3::new(1.0, 0.0, -rotated.y, 0.0, 1.0, rotated.x, 0.0, 0.0, 1.0);
    // d(t_ac, yaw_ac) / d(x_bc, y_bc, yaw_bc)
    let r = a_b.rotation.to_rotation_matrix();
    let m = r.matrix();
    let j2 = Matrix3::new(
        m[(0, 0)],
        m[(0, 1)],
        0.0,
        m[(1, 0)],
        m[(1, 1)],
        0.0,
        0.0,
        0.0,
        1.0,
    );
    let cov = j1 * cov_ab * j1.transpose() + j2 * cov_bc * j2.transpose();
    (a_b * b_c, symmetrise(&cov))
}

/// `(m + m^T) / 2`: removes round-off asymmetry.
pub fn symmetrise(m: &Matrix3<f64>) -> Matrix3<f64> {
    (m + m.transpose()) * 0.5
}

/// The information matrix (inverse covariance) of a covariance, regularised so that every
/// eigenvalue of the covariance is at least `floor` (m^2 / rad^2): near-singular or
/// non-positive covariances never produce infinite or negative information. A covariance with
/// a non-finite entry is treated as unknown: information `1e-6 * I` (a 1000 m / 1000 rad
/// standard deviation).
pub fn information_from_covariance(cov: &Matrix3<f64>, floor: f64) -> Matrix3<f64> {
    if !cov.iter().all(|v| v.is_finite()) {
        return Matrix3::identity() * 1e-6;
    }
    let eig = symmetrise(cov).symmetric_eigen();
    let mut inv_diag = Matrix3::zeros();
    for i in 0..3 {
        let v = eig.eigenvalues[i];
        let v = v.max(floor);
        inv_diag[(i, i)] = 1.0 / v;
    }
    symmetrise(&(eig.eigenvectors * inv_diag * eig.eigenvectors.transpose()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use radar_io::pose_from_xyyaw;

    #[test]
    fn pure_translation_covariances_add() {
        let a = pose_from_xyyaw(1.0, 0.0, 0.0);
        let cov = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.01, 0.02, 0.0));
        let (p, c) = compose_with_covariance(&a, &cov, &a, &cov);
        assert!((p.translation.vector.x - 2.0).abs() < 1e-12);
        assert!((c[(0, 0)] - 0.02).abs() < 1e-12);
        assert!((c[(1, 1)] - 0.04).abs() < 1e-12);
    }

    #[test]
    fn yaw_uncertainty_of_the_first_factor_moves_the_second_sideways() {
        // 1 m forward with yaw variance s: the end point's lateral (y) variance grows by s * 1^2.
        let a = pose_from_xyyaw(0.0, 0.0, 0.0);
        let b = pose_from_xyyaw(1.0, 0.0, 0.0);
        let cov_a = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.0, 0.0, 0.01));
        let (_, c) = compose_with_covariance(&a, &cov_a, &b, &Matrix3::zeros());
        assert!((c[(1, 1)] - 0.01).abs() < 1e-12);
        assert!((c[(1, 2)] - 0.01).abs() < 1e-12);
        assert!(c[(0, 0)].abs() < 1e-12);
    }

    #[test]
    fn rotated_first_factor_rotates_the_second_covariance() {
        let a = pose_from_xyyaw(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let cov_b = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.04, 0.0, 0.0));
        let (_, c) = compose_with_covariance(&a, &Matrix3::zeros(), &a, &cov_b);
        assert!(c[(0, 0)].abs() < 1e-12);
        assert!((c[(1, 1)] - 0.04).abs() < 1e-12);
    }

    #[test]
    fn information_is_regularised() {
        let info = information_from_covariance(&Matrix3::zeros(), 1e-6);
        assert!((info[(0, 0)] - 1e6).abs() < 1e-3);
        let info = information_from_covariance(&Matrix3::from_diagonal_element(f64::NAN), 1e-6);
        assert!(info.iter().all(|v| v.is_finite()));
        let cov = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.25, 1.0, 0.01));
        let info = information_from_covariance(&cov, 1e-9);
        assert!((info[(0, 0)] - 4.0).abs() < 1e-9);
        assert!((info[(2, 2)] - 100.0).abs() < 1e-6);
    }
}
