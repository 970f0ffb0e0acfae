//! Robust kernels over the squared whitened error `s = e^T Omega e` (chi2 of one edge).

/// A robust kernel `rho(s)` applied to an edge's chi2 `s`; the optimiser minimises
/// `sum rho(s_k)` by iteratively reweighted least squares with weight `rho'(s)`.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum RobustKernel {
    /// Plain least squares, `rho(s) = s`.
    #[default]
    None,
    /// Huber with threshold `delta` on the whitened error norm: quadratic below `delta`,
    /// linear above. g2o's convention: `rho(s) = s` for `s <= delta^2`, else
    /// `2 delta sqrt(s) - delta^2`.
    Huber {
        /// Threshold on `sqrt(s)` (whitened units, e.g. 1.345 or 3).
        delta: f64,
    },
    /// Cauchy (Lorentzian): `rho(s) = c^2 ln(1 + s / c^2)`.
    Cauchy {
        /// Scale `c` in whitened units.
        c: f64,
    },
    /// Dynamic covariance scaling (Agarwal et al., ICRA 2013): the information is scaled by
    /// `k^2` with `k = min(1, 2 phi / (phi + s))`. As a kernel (the closed form of switchable
    /// constraints) `rho(s) = s` for `s <= phi`, else `phi (3 s - phi) / (phi + s)` (bounded by
    /// `3 phi`), whose derivative is exactly `k^2`, so damping decisions see a consistent cost.
    Dcs {
        /// `phi`, in chi2 units (1 in the paper; larger keeps more closures).
        phi: f64,
    },
}

impl RobustKernel {
    /// `(rho(s), weight)` where the weight multiplies the edge's information in the
    /// normal equations (`rho'(s)`, or `k^2` for DCS).
    #[inline]
    pub fn evaluate(&self, s: f64) -> (f64, f64) {
        match *self {
            RobustKernel::None => (s, 1.0),
            RobustKernel::Huber { delta } => {
                let d2 = delta * delta;
                if s <= d2 {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * delta * r - d2, delta / r)
                }
            }
            RobustKernel::Cauchy { c } => {
                let c2 = c * c;
                (c2 * (s / c2).ln_1p(), 1.0 / (1.0 + s / c2))
            }
            RobustKernel::Dcs { phi } => {
                if s <= phi {
                    (s, 1.0)
                } else {
                    let k = 2.0 * phi / (phi + s);
                    (phi * (3.0 * s - phi) / (phi + s), k * k)
                }
            }
        }
    }

    /// Checks the parameter is finite and positive.
    pub fn validate(&self) -> crate::Result<()> {
        let p = match *self {
            RobustKernel::None => return Ok(()),
            RobustKernel::Huber { delta } => delta,
            RobustKernel::Cauchy { c } => c,
            RobustKernel::Dcs { phi } => phi,
        };
        if p.is_finite() && p > 0.0 {
            Ok(())
        } else {
            Err(crate::PoseGraphError::InvalidArgument(format!(
                "robust kernel parameter must be finite and > 0: {self:?}"
            )))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_derivatives() {
        for k in [
            RobustKernel::Huber { delta: 1.5 },
            RobustKernel::Cauchy { c: 2.0 },
            RobustKernel::Dcs { phi: 1.0 },
            RobustKernel::None,
        ] {
            for &s in &[0.3, 1.0, 4.0, 30.0] {
                let h = 1e-6;
                let d = (k.evaluate(s + h).0 - k.evaluate(s - h).0) / (2.0 * h);
                assert!((d - k.evaluate(s).1).abs() < 1e-6, "{k:?} at {s}");
            }
        }
    }

    #[test]
    fn dcs_scales_large_errors_down() {
        let k = RobustKernel::Dcs { phi: 1.0 };
        assert_eq!(k.evaluate(0.5), (0.5, 1.0));
        let (rho, w) = k.evaluate(99.0);
        assert!((w - 0.0004).abs() < 1e-12 && (rho - 2.96).abs() < 1e-9);
    }
}
