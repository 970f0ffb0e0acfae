//! A uniform grid over the world's surfaces for fast ray casting (Amanatides-Woo traversal).

use crate::world::{Shape, Surface, SurfaceHit};

/// Cells of `cell` metres covering the surfaces' bounds plus a margin; each cell lists the
/// surfaces that touch it (compressed rows).
#[derive(Debug, Clone)]
pub(crate) struct SegmentGrid {
    origin: [f64; 2],
    cell: f64,
    nx: usize,
    ny: usize,
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl SegmentGrid {
    /// Builds the grid; `margin` metres of empty cells surround the surfaces so sensors
    /// near the world stay inside.
    pub(crate) fn build(surfaces: &[Surface], cell: f64, margin: f64) -> Self {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for s in surfaces {
            let (a, b) = bbox(s);
            for k in 0..2 {
                lo[k] = lo[k].min(a[k]);
                hi[k] = hi[k].max(b[k]);
            }
        }
        if surfaces.is_empty() {
            lo = [0.0, 0.0];
            hi = [0.0, 0.0];
        }
        let origin = [lo[0] - margin, lo[1] - margin];
        let nx = (((hi[0] - lo[0]) + 2.0 * margin) / cell).ceil().max(1.0) as usize;
        let ny = (((hi[1] - lo[1]) + 2.0 * margin) / cell).ceil().max(1.0) as usize;
        let mut counts = vec![0u32; nx * ny + 1];
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for (id, s) in surfaces.iter().enumerate() {
            let (a, b) = bbox(s);
            let cx0 =
                (((a[0] - origin[0]) / cell).floor() as isize).clamp(0, nx as isize - 1) as usize;
            let cx1 =
                (((b[0] - origin[0]) / cell).floor() as isize).clamp(0, nx as isize - 1) as usize;
            let cy0 =
                (((a[1] - origin[1]) / cell).floor() as isize).clamp(0, ny as isize - 1) as usize;
            let cy1 =
                (((b[1] - origin[1]) / cell).floor() as isize).clamp(0, ny as isize - 1) as usize;
            for cy in cy0..=cy1 {
                for cx in cx0..=cx1 {
                    let centre = [
                        origin[0] + (cx as f64 + 0.5) * cell,
                        origin[1] + (cy as f64 + 0.5) * cell,
                    ];
                    if touches(s, centre, 0.5 * cell) {
                        let c = cy * nx + cx;
                        counts[c] += 1;
                        pairs.push((c as u32, id as u32));
                    }
                }
            }
        }
        let mut starts = vec![0u32; nx * ny + 1];
        for c in 0..nx * ny {
            starts[c + 1] = starts[c] + counts[c];
        }
        let mut fill = starts.clone();
        let mut items = vec![0u32; pairs.len()];
        for (c, id) in pairs {
            let slot = &mut fill[c as usize];
            items[*slot as usize] = id;
            *slot += 1;
        }
        SegmentGrid {
            origin,
            cell,
            nx,
            ny,
            starts,
            items,
        }
    }

    /// Walks the cells the ray `origin + t dir` crosses for `t` in `[t_min, t_max]`,
    /// calling `visit(surface ids, t_lo, t_hi, scratch)` with the ray interval inside the
    /// cell, in order, until `visit` returns false.
    pub(crate) fn traverse(
        &self,
        o: [f64; 2],
        d: [f64; 2],
        t_min: f64,
        t_max: f64,
        mut visit: impl FnMut(&[u32], f64, f64, &mut Vec<SurfaceHit>) -> bool,
    ) {
        // clip the ray to the grid box
        let size = [self.nx as f64 * self.cell, self.ny as f64 * self.cell];
        let mut t0 = t_min.max(0.0);
        let mut t1 = t_max;
        for k in 0..2 {
            let lo = self.origin[k];
            let hi = lo + size[k];
            if d[k].abs() < 1e-15 {
                if o[k] < lo || o[k] > hi {
                    return;
                }
            } else {
                let (mut a, mut b) = ((lo - o[k]) / d[k], (hi - o[k]) / d[k]);
                if a > b {
                    std::mem::swap(&mut a, &mut b);
                }
                t0 = t0.max(a);
                t1 = t1.min(b);
            }
        }
        if t0 > t1 {
            return;
        }
        let p = [o[0] + t0 * d[0], o[1] + t0 * d[1]];
        let mut cx =
            (((p[0] - self.origin[0]) / self.cell).floor() as isize).clamp(0, self.nx as isize - 1);
        let mut cy =
            (((p[1] - self.origin[1]) / self.cell).floor() as isize).clamp(0, self.ny as isize - 1);
        let step = |dk: f64| if dk > 0.0 { 1isize } else { -1isize };
        let (sx, sy) = (step(d[0]), step(d[1]));
        let next_boundary = |c: isize, s: isize, k: usize| -> f64 {
            let edge = self.origin[k] + (c + if s > 0 { 1 } else { 0 }) as f64 * self.cell;
            if d[k].abs() < 1e-15 {
                f64::INFINITY
            } else {
                (edge - o[k]) / d[k]
            }
        };
        let mut tmx = next_boundary(cx, sx, 0);
        let mut tmy = next_boundary(cy, sy, 1);
        let tdx = if d[0].abs() < 1e-15 {
            f64::INFINITY
        } else {
            self.cell / d[0].abs()
        };
        let tdy = if d[1].abs() < 1e-15 {
            f64::INFINITY
        } else {
            self.cell / d[1].abs()
        };
        let mut t_enter = t0;
        let mut scratch = Vec::with_capacity(16);
        loop {
            let t_exit = tmx.min(tmy).min(t1);
            let c = cy as usize * self.nx + cx as usize;
            let (a, b) = (self.starts[c] as usize, self.starts[c + 1] as usize);
            if b > a && !visit(&self.items[a..b], t_enter, t_exit, &mut scratch) {
                return;
            }
            if t_exit >= t1 {
                return;
            }
            t_enter = t_exit;
            if tmx < tmy {
                cx += sx;
                tmx += tdx;
                if cx < 0 || cx >= self.nx as isize {
                    return;
                }
            } else {
                cy += sy;
                tmy += tdy;
                if cy < 0 || cy >= self.ny as isize {
                    return;
                }
            }
        }
    }
}

fn bbox(s: &Surface) -> ([f64; 2], [f64; 2]) {
    match s.shape {
        Shape::Segment { a, b } => (
            [a[0].min(b[0]), a[1].min(b[1])],
            [a[0].max(b[0]), a[1].max(b[1])],
        ),
        Shape::Circle { centre, radius } => (
            [centre[0] - radius, centre[1] - radius],
            [centre[0] + radius, centre[1] + radius],
        ),
    }
}

/// Whether the surface comes within the square of half-side `h` around `c` (conservative:
/// tested against the circumscribed circle).
fn touches(s: &Surface, c: [f64; 2], h: f64) -> bool {
    let reach = h * std::f64::consts::SQRT_2 + 1e-6;
    match s.shape {
        Shape::Segment { a, b } => point_segment_distance(c, a, b) <= reach,
        Shape::Circle { centre, radius } => {
            (centre[0] - c[0]).hypot(centre[1] - c[1]) <= reach + radius
        }
    }
}

/// Distance from point `p` to segment `a`-`b`, metres.
pub(crate) fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let e = [b[0] - a[0], b[1] - a[1]];
    let l2 = e[0] * e[0] + e[1] * e[1];
    let u = if l2 > 0.0 {
        (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - u * e[0]).hypot(p[1] - a[1] - u * e[1])
}
