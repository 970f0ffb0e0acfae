//! The circular field of view of a square Cartesian radar image: the disk of the image's
//! half width about the sensor (its centre pixel), so that no content enters or leaves the
//! field of view as the image turns.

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

    /// The inclusive column span of row `i` inside the disk (empty when `lo > hi`).
    pub(crate) fn span(&self, i: usize) -> (usize, usize) {
        self.spans[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_disk_holds_the_pixels_within_half_the_width() {
        let w = 101;
        let disk = Disk::new(w);
        let c = (w / 2) as f64;
        for i in 0..w {
            let (lo, hi) = disk.span(i);
            for j in 0..w {
                let (di, dj) = (i as f64 - c, j as f64 - c);
                let inside = di * di + dj * dj <= c * c;
                assert_eq!(inside, lo <= j && j <= hi, "({i}, {j})");
            }
        }
        assert_eq!(disk.span(w / 2), (0, w - 1));
    }
}
