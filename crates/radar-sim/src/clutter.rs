//! Distributed ground clutter: a world-fixed map of weak backscatter (verges, lawns,
//! kerbs, rough ground, low vegetation) sampled along each azimuth up to the first opaque
//! surface. Being fixed in the world, its texture moves with the scene like real clutter.

use crate::rng;

/// A raster of relative clutter reflectivity (0 on roads), 1 m cells.
#[derive(Debug, Clone)]
pub struct ClutterMap {
    origin: [f64; 2],
    cell: f64,
    nx: usize,
    ny: usize,
    values: Vec<f32>,
}

impl ClutterMap {
    /// A map over `lo`..`hi` (metres) from hashed value noise at 6 m and 1.5 m (patchy),
    /// zero within `road_clearance` metres of any of `road_points`.
    pub fn generate(
        lo: [f64; 2],
        hi: [f64; 2],
        road_points: &[[f64; 2]],
        road_clearance: f64,
        seed: u64,
    ) -> Self {
        let cell = 1.0;
        let nx = ((hi[0] - lo[0]) / cell).ceil().max(1.0) as usize;
        let ny = ((hi[1] - lo[1]) / cell).ceil().max(1.0) as usize;
        let noise = |x: f64, y: f64, scale: f64, salt: u64| -> f64 {
            let (fx, fy) = (x / scale, y / scale);
            let (ix, iy) = (fx.floor(), fy.floor());
            let (u, v) = (fx - ix, fy - iy);
            let h = |a: f64, b: f64| -> f64 {
                let k = ((a as i64 as u64) << 32) ^ (b as i64 as u64 & 0xffff_ffff);
                (rng::mix(seed ^ rng::mix(k ^ salt)) >> 11) as f64 / (1u64 << 53) as f64
            };
            let (su, sv) = (u * u * (3.0 - 2.0 * u), v * v * (3.0 - 2.0 * v));
            let top = h(ix, iy) * (1.0 - su) + h(ix + 1.0, iy) * su;
            let bot = h(ix, iy + 1.0) * (1.0 - su) + h(ix + 1.0, iy + 1.0) * su;
            top * (1.0 - sv) + bot * sv
        };
        let mut values = vec![0f32; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let (x, y) = (
                    lo[0] + (i as f64 + 0.5) * cell,
                    lo[1] + (j as f64 + 0.5) * cell,
                );
                let coarse = noise(x, y, 6.0, 1);
                let fine = noise(x, y, 1.5, 2);
                // patches: strongly skewed (most ground weak, some patches bright)
                let v = (coarse * 1.4).powi(4) * (0.3 + fine);
                values[j * nx + i] = v as f32;
            }
        }
        // clear the road corridor
        let r = road_clearance.ceil() as isize;
        for p in road_points {
            let ci = ((p[0] - lo[0]) / cell).floor() as isize;
            let cj = ((p[1] - lo[1]) / cell).floor() as isize;
            for dj in -r..=r {
                for di in -r..=r {
                    let (i, j) = (ci + di, cj + dj);
                    if i < 0 || j < 0 || i >= nx as isize || j >= ny as isize {
                        continue;
                    }
                    let (x, y) = (
                        lo[0] + (i as f64 + 0.5) * cell,
                        lo[1] + (j as f64 + 0.5) * cell,
                    );
                    if (x - p[0]).hypot(y - p[1]) < road_clearance {
                        values[j as usize * nx + i as usize] = 0.0;
                    }
                }
            }
        }
        ClutterMap {
            origin: lo,
            cell,
            nx,
            ny,
            values,
        }
    }

    /// Clears (paves) the quadrilateral with corners `q` in order (sampled every 0.25 m
    /// along both pairs of opposite sides).
    pub fn clear_quad(&mut self, q: [[f64; 2]; 4]) {
        let len = |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]).hypot(b[1] - a[1]);
        let nu = (len(q[0], q[1]).max(len(q[3], q[2])) / 0.25)
            .ceil()
            .max(1.0) as usize;
        let nv = (len(q[0], q[3]).max(len(q[1], q[2])) / 0.25)
            .ceil()
            .max(1.0) as usize;
        let lerp =
            |a: [f64; 2], b: [f64; 2], t: f64| [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        for i in 0..=nu {
            let u = i as f64 / nu as f64;
            let (near, far) = (lerp(q[0], q[1], u), lerp(q[3], q[2], u));
            for j in 0..=nv {
                let p = lerp(near, far, j as f64 / nv as f64);
                let ci = ((p[0] - self.origin[0]) / self.cell).floor();
                let cj = ((p[1] - self.origin[1]) / self.cell).floor();
                if ci >= 0.0 && cj >= 0.0 && ci < self.nx as f64 && cj < self.ny as f64 {
                    self.values[cj as usize * self.nx + ci as usize] = 0.0;
                }
            }
        }
    }

    /// Relative reflectivity at (x, y), metres (0 outside the map).
    #[inline]
    pub fn at(&self, p: [f64; 2]) -> f32 {
        let i = ((p[0] - self.origin[0]) / self.cell).floor();
        let j = ((p[1] - self.origin[1]) / self.cell).floor();
        if i < 0.0 || j < 0.0 || i >= self.nx as f64 || j >= self.ny as f64 {
            return 0.0;
        }
        self.values[j as usize * self.nx + i as usize]
    }
}
