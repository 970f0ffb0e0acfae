//! Bilinear rotation of a square Cartesian radar image about the sensor (its centre pixel),
//! restricted to the disk of the image's half width so that no content enters or leaves
//! the field of view as the image turns.

/// The circular field of view of a `w x w` image: radius `c = w / 2` pixels about pixel
/// `(c, c)`; for each row the inclusive column span inside the disk (empty when `lo > hi`).
#[derive(Debug, Clone)]
pub(crate) struct Disk {
    w: usize,
    spans: Vec<(usize, usize)>,
}

impl Disk {
    /// The disk of a `w x w` image.
    pub(crate) fn new(w: usize) -> Self {
        let c = (w / 2) as f64;
        let r2 = c * c;
        let spans = (0..w)
            .map(|i| {
                let di = i as f64 - c;
                let rem = r2 - di * di;
                if rem < 0.0 {
                    (1, 0)
                } else {
                    let half = rem.sqrt().floor() as usize;
                    (w / 2 - half.min(w / 2), (w / 2 + half).min(w - 1))
                }
            })
            .collect();
        Self { w, spans }
    }

    /// Side of the image.
    pub(crate) fn width(&self) -> usize {
        self.w
    }

    /// Copies the disk of the `w x w` `src` into the top-left of the row-major `n x n` `dst`
    /// (whose other pixels must already be zero); returns the sum of squares copied.
    pub(crate) fn copy_into(&self, src: &[f32], dst: &mut [f32], n: usize) -> f64 {
        let w = self.w;
        let mut energy = 0.0f64;
        for i in 0..w {
            let (lo, hi) = self.spans[i];
            if lo > hi {
                continue;
            }
            let s = &src[i * w + lo..=i * w + hi];
            let d = &mut dst[i * n + lo..=i * n + hi];
            d.copy_from_slice(s);
            energy += s.iter().map(|&v| (v as f64) * (v as f64)).sum::<f64>();
        }
        energy
    }

    /// Writes `src` rotated by yaw `theta` (radians, positive = right turn) about the centre
    /// into the top-left of `dst` (`n x n`, pixels outside the disk untouched, to be zero):
    /// `dst(q) = src(R(theta)^T q)` in the sensor frame (x up, y right), bilinear, zero
    /// outside `src`. Returns the sum of squares written.
    pub(crate) fn rotate_into(&self, src: &[f32], theta: f64, dst: &mut [f32], n: usize) -> f64 {
        let w = self.w;
        let c = (w / 2) as f64;
        let (s, co) = theta.sin_cos();
        let mut energy = 0.0f64;
        let limit = (w - 1) as f32;
        for i in 0..w {
            let (lo, hi) = self.spans[i];
            if lo > hi {
                continue;
            }
            let qx = c - i as f64;
            // source pixel of (i, j): i' = c - (cos qx + sin qy), j' = c + (-sin qx + cos qy)
            let qy0 = lo as f64 - c;
            let si0 = (c - (co * qx + s * qy0)) as f32;
            let sj0 = (c + (-s * qx + co * qy0)) as f32;
            let (ds, dc) = (s as f32, co as f32);
            let out = &mut dst[i * n + lo..=i * n + hi];
            let mut row_energy = 0.0f32;
            for (jj, o) in out.iter_mut().enumerate() {
                let t = jj as f32;
                let si = si0 - ds * t;
                let sj = sj0 + dc * t;
                let v = if si >= 0.0 && sj >= 0.0 && si < limit && sj < limit {
                    // interior: all four taps inside (truncation = floor for si, sj >= 0)
                    let (i0, j0) = (si as usize, sj as usize);
                    let (ti, tj) = (si - i0 as f32, sj - j0 as f32);
                    let b = i0 * w + j0;
                    let (r0, r1) = (&src[b..b + 2], &src[b + w..b + w + 2]);
                    let top = r0[0] + (r0[1] - r0[0]) * tj;
                    let bot = r1[0] + (r1[1] - r1[0]) * tj;
                    top + (bot - top) * ti
                } else {
                    bilinear_clamped(src, w, si, sj)
                };
                *o = v;
                row_energy += v * v;
            }
            energy += row_energy as f64;
        }
        energy
    }
}

/// Bilinear sample at `(si, sj)` with zero outside the `w x w` image.
fn bilinear_clamped(src: &[f32], w: usize, si: f32, sj: f32) -> f32 {
    let (fi, fj) = (si.floor(), sj.floor());
    let (i0, j0) = (fi as isize, fj as isize);
    let (ti, tj) = (si - fi, sj - fj);
    let wi = w as isize;
    let at = |ii: isize, jj: isize| -> f32 {
        if ii >= 0 && jj >= 0 && ii < wi && jj < wi {
            src[ii as usize * w + jj as usize]
        } else {
            0.0
        }
    };
    let top = at(i0, j0) * (1.0 - tj) + at(i0, j0 + 1) * tj;
    let bot = at(i0 + 1, j0) * (1.0 - tj) + at(i0 + 1, j0 + 1) * tj;
    top * (1.0 - ti) + bot * ti
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_moves_a_forward_point_to_the_right_for_a_right_turn() {
        // A point 10 px ahead of the sensor in the later frame; rotating by +90 deg
        // (R maps x onto y) must put it 10 px to the right.
        let w = 41;
        let c = w / 2;
        let mut src = vec![0.0f32; w * w];
        src[(c - 10) * w + c] = 1.0;
        let disk = Disk::new(w);
        let mut dst = vec![0.0f32; w * w];
        disk.rotate_into(&src, std::f64::consts::FRAC_PI_2, &mut dst, w);
        let (best, _) = dst
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap();
        assert_eq!((best / w, best % w), (c, c + 10));
    }

    #[test]
    fn zero_rotation_is_the_disk_copy() {
        let w = 21;
        let src: Vec<f32> = (0..w * w).map(|i| (i % 13) as f32).collect();
        let disk = Disk::new(w);
        let mut a = vec![0.0f32; 32 * 32];
        let mut b = vec![0.0f32; 32 * 32];
        let ea = disk.rotate_into(&src, 0.0, &mut a, 32);
        let eb = disk.copy_into(&src, &mut b, 32);
        assert_eq!(a, b);
        assert!((ea - eb).abs() < 1e-6 * eb);
    }
}
