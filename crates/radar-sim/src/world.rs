//! The static world: surfaces (segments and small round objects) with radar materials,
//! point reflectors (poles, signs, trunks), and a uniform grid for fast ray casting.
//!
//! Coordinates are world metres, in the route's frame. A world is a pure function of its
//! config, the route's roads and the seed, so every revisit sees the same structure.

use serde::{Deserialize, Serialize};

use crate::clutter::ClutterMap;
use crate::grid::SegmentGrid;

/// Radar materials of surfaces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Material {
    /// Concrete facades and walls: strong, partly specular.
    Concrete,
    /// Brick facades: a little weaker and rougher than concrete.
    Brick,
    /// Glass frontages: mostly specular, partly transparent.
    Glass,
    /// Railings, containers, vans and buses: very strong, specular, opaque.
    Metal,
    /// Car bodies: strong and specular, but the roof-mounted beam mostly passes over them.
    Car,
    /// Low garden walls: like brick, but the beam partly passes over them.
    LowWall,
    /// Wooden fences: weak, partly transparent (low: the roof-mounted beam passes over).
    Wood,
    /// Hedges and tree canopies: weak diffuse clutter, mostly transparent (the real data
    /// was recorded in January: bare trees).
    Vegetation,
    /// Kerbs, bins, bollards, grass tufts: very weak diffuse clutter.
    Clutter,
}

/// Radar properties of a [`Material`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MaterialProps {
    /// Backscatter relative to concrete at normal incidence (linear power).
    pub reflectivity: f64,
    /// Fraction of the backscatter that is specular (narrow around normal incidence).
    pub specular: f64,
    /// One-way power transmission through the surface (0 = opaque).
    pub transmission: f64,
    /// Fraction of the return coming from structure just behind the surface (window
    /// recesses, interiors, foliage), spread over the sensor's volume-tail depth.
    pub volume: f64,
}

impl Material {
    /// The radar properties of this material.
    pub fn props(self) -> MaterialProps {
        let (reflectivity, specular, transmission, volume) = match self {
            Material::Concrete => (1.0, 0.4, 0.0, 0.05),
            Material::Brick => (0.7, 0.3, 0.0, 0.06),
            Material::Glass => (0.5, 0.85, 0.25, 0.15),
            Material::Metal => (2.5, 0.8, 0.0, 0.02),
            Material::Car => (2.0, 0.7, 0.85, 0.05),
            Material::LowWall => (0.5, 0.3, 0.6, 0.05),
            Material::Wood => (0.25, 0.2, 0.6, 0.06),
            Material::Vegetation => (0.06, 0.0, 0.96, 0.3),
            Material::Clutter => (0.04, 0.0, 0.95, 0.0),
        };
        MaterialProps {
            reflectivity,
            specular,
            transmission,
            volume,
        }
    }

    /// Backscatter gain at incidence angle with cosine `cos_inc` (1 at normal incidence):
    /// a diffuse `0.3 + 0.7 cos` term (rough surfaces still return at grazing angles) plus
    /// a specular `cos^12` term.
    pub fn incidence_gain(self, cos_inc: f64) -> f64 {
        let p = self.props();
        let c = cos_inc.clamp(0.0, 1.0);
        (1.0 - p.specular) * (0.3 + 0.7 * c) + p.specular * c.powi(12)
    }

    /// Backscatter gain of world model v3 at incidence cosine `cos_inc`: the rough part of
    /// the surface as Lambert's law `cos^diffuse_exponent` (2: a wall's flat parts return
    /// little at grazing incidence; what returns there are its discrete details, window
    /// reveals, sills, pipes, modelled as point reflectors) plus the specular `cos^12` term.
    pub fn incidence_gain_lambert(self, cos_inc: f64, diffuse_exponent: f64) -> f64 {
        let p = self.props();
        let c = cos_inc.clamp(0.0, 1.0);
        (1.0 - p.specular) * c.powf(diffuse_exponent) + p.specular * c.powi(12)
    }
}

/// A surface shape in world metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// A straight wall from `a` to `b`.
    Segment {
        /// One end (x, y).
        a: [f64; 2],
        /// The other end (x, y).
        b: [f64; 2],
    },
    /// A round object (a bush, a canopy clump, a bin).
    Circle {
        /// Centre (x, y).
        centre: [f64; 2],
        /// Radius, metres.
        radius: f64,
    },
}

/// A surface of the world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Surface {
    /// Geometry.
    pub shape: Shape,
    /// Radar material.
    pub material: Material,
}

/// A point-like reflector (lamp post, sign, tree trunk): seen with the full beam pattern at
/// any range, never occluding.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PointReflector {
    /// Position (x, y), metres.
    pub position: [f64; 2],
    /// Radar cross-section relative to 1 m of concrete wall at normal incidence (linear).
    pub rcs: f64,
    /// Above the first row of buildings (chimneys, masts, rooftop plant, tall tree
    /// crowns; world model v2): never occluded, and inside the skyline's full-beam range
    /// weakened as the skyline layer.
    #[serde(default)]
    pub elevated: bool,
}

/// The static world with its ray-casting acceleration grid.
///
/// Besides the ground-level surfaces (which occlude each other), a world may have a
/// *skyline* layer (world model v2): the upper storeys and roofs of taller buildings
/// behind the first row, which the roof-mounted sensor sees over the buildings in front.
/// Skyline surfaces are occluded only by each other.
#[derive(Debug, Clone)]
pub struct World {
    surfaces: Vec<Surface>,
    points: Vec<PointReflector>,
    grid: SegmentGrid,
    clutter: Option<ClutterMap>,
    skyline: Vec<Surface>,
    skyline_grid: Option<SegmentGrid>,
    heights: Option<Heights>,
    point_facings: Option<Vec<[f32; 2]>>,
    point_protrusions: Option<Vec<f32>>,
}

/// Heights of a world's structures (world model v3), metres above the ground: one per
/// ground-level surface, skyline surface and point reflector, in their orders.
#[derive(Debug, Clone, PartialEq)]
pub struct Heights {
    /// Per [`World::surfaces`] entry.
    pub surfaces: Vec<f32>,
    /// Per [`World::skyline`] entry.
    pub skyline: Vec<f32>,
    /// Per [`World::points`] entry.
    pub points: Vec<f32>,
}

/// A ray intersection with a surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Distance along the (unit) ray, metres.
    pub t: f64,
    /// |cos| of the incidence angle (1 = normal incidence).
    pub cos_incidence: f64,
    /// Index of the surface in [`World::surfaces`].
    pub surface: u32,
    /// Unit surface normal (x, y), facing the ray origin.
    pub normal: [f64; 2],
    /// Length of surface beyond the hit point on the side away from the ray origin,
    /// metres (bounds the range footprint of a grazing ray).
    pub remaining_m: f64,
}

impl World {
    /// A world made of the given surfaces and point reflectors (e.g. a hand-made test
    /// scene). `cell_m` is the ray-casting grid cell size (metres, e.g. 4).
    pub fn from_parts(surfaces: Vec<Surface>, points: Vec<PointReflector>, cell_m: f64) -> Self {
        let grid = SegmentGrid::build(&surfaces, cell_m.max(0.5), 200.0);
        World {
            surfaces,
            points,
            grid,
            clutter: None,
            skyline: Vec::new(),
            skyline_grid: None,
            heights: None,
            point_facings: None,
            point_protrusions: None,
        }
    }

    /// The same world with heights (world model v3: what the sight line over the first
    /// row hides, see [`World::horizon_slope`]). Each list must match its layer's length.
    pub fn with_heights(mut self, heights: Heights) -> Self {
        assert_eq!(
            heights.surfaces.len(),
            self.surfaces.len(),
            "surface heights"
        );
        assert_eq!(heights.skyline.len(), self.skyline.len(), "skyline heights");
        assert_eq!(heights.points.len(), self.points.len(), "point heights");
        self.heights = Some(heights);
        self
    }

    /// The same world with the outward unit normal of the facade each point reflector sits
    /// on (world model v3: facade details; `[0, 0]` for free-standing points), one per
    /// [`World::points`] entry.
    pub fn with_point_facings(mut self, facings: Vec<[f32; 2]>) -> Self {
        assert_eq!(facings.len(), self.points.len(), "point facings");
        self.point_facings = Some(facings);
        self
    }

    /// The same world with the facade protrusions marked (world model v3): per
    /// [`World::points`] entry, a protrusion's depth over the facade run in front of it
    /// (the sine of the grazing angle below which the protrusion in front hides it), 0 for
    /// every other point. A protrusion forms a dihedral with its facade (see
    /// [`crate::FacadeConfig::protrusion_spacing_m`]); it needs a facing.
    pub fn with_point_protrusions(mut self, protrusions: Vec<f32>) -> Self {
        assert_eq!(protrusions.len(), self.points.len(), "point protrusions");
        self.point_protrusions = Some(protrusions);
        self
    }

    /// The depth-over-run ratio of point reflector `i` if it is a facade protrusion (world
    /// model v3, see [`World::with_point_protrusions`]).
    pub fn point_protrusion(&self, i: usize) -> Option<f64> {
        let r = self.point_protrusions.as_ref()?[i];
        (r > 0.0).then_some(r as f64)
    }

    /// The outward normal of the facade point reflector `i` sits on, if the world has
    /// them and the point is on a facade (world model v3).
    pub fn point_facing(&self, i: usize) -> Option<[f64; 2]> {
        let n = self.point_facings.as_ref()?[i];
        (n != [0.0, 0.0]).then(|| [n[0] as f64, n[1] as f64])
    }

    /// The structures' heights, if the world has them (world model v3).
    pub fn heights(&self) -> Option<&Heights> {
        self.heights.as_ref()
    }

    /// The sight line over the opaque ground-level surfaces (two-way transmission below
    /// 0.5) along the ray for `t` in `[t_min, t_max]`, seen from a sensor `sensor_height_m`
    /// above the ground: appends `(t, slope)` to `out` each time the steepest slope (rise
    /// over range) so far grows, so a structure of height `h` at range `t` is seen over them
    /// only if `(h - sensor_height_m) / t` exceeds the slope of the last entry before `t`.
    /// Stops once a structure rising `stop_rise` above the sensor beyond the current hit
    /// could no longer clear the line.
    /// Nothing is appended without heights.
    #[allow(clippy::too_many_arguments)]
    pub fn sight_line(
        &self,
        origin: [f64; 2],
        dir: [f64; 2],
        t_min: f64,
        t_max: f64,
        sensor_height_m: f64,
        stop_rise: f64,
        out: &mut Vec<(f64, f64)>,
    ) {
        let Some(h) = &self.heights else {
            return;
        };
        let mut slope = f64::NEG_INFINITY;
        self.cast(origin, dir, t_min, t_max, |hit, s| {
            let one_way = s.material.props().transmission;
            if one_way * one_way < 0.5 {
                let rise = h.surfaces[hit.surface as usize] as f64 - sensor_height_m;
                let sl = rise / hit.t.max(1e-3);
                if sl > slope {
                    slope = sl;
                    out.push((hit.t, sl));
                }
            }
            slope * hit.t < stop_rise
        });
    }

    /// Slope of the steepest sight line over the opaque ground-level surfaces along the ray
    /// for `t` in `[t_min, t_max]` (see [`World::sight_line`]); `f64::NEG_INFINITY` without
    /// heights or with nothing opaque in the way.
    pub fn horizon_slope(
        &self,
        origin: [f64; 2],
        dir: [f64; 2],
        t_min: f64,
        t_max: f64,
        sensor_height_m: f64,
    ) -> f64 {
        let mut line = Vec::new();
        self.sight_line(
            origin,
            dir,
            t_min,
            t_max,
            sensor_height_m,
            f64::INFINITY,
            &mut line,
        );
        line.last().map_or(f64::NEG_INFINITY, |&(_, s)| s)
    }

    /// The same world with a skyline layer (see [`World`]); `cell_m` as in
    /// [`World::from_parts`].
    pub fn with_skyline(mut self, skyline: Vec<Surface>, cell_m: f64) -> Self {
        self.skyline_grid =
            (!skyline.is_empty()).then(|| SegmentGrid::build(&skyline, cell_m.max(0.5), 200.0));
        self.skyline = skyline;
        self
    }

    /// The skyline surfaces (empty in a world without that layer).
    pub fn skyline(&self) -> &[Surface] {
        &self.skyline
    }

    /// The same world with distributed ground clutter.
    pub fn with_clutter(mut self, clutter: ClutterMap) -> Self {
        self.clutter = Some(clutter);
        self
    }

    /// The distributed ground clutter, if any.
    pub fn clutter(&self) -> Option<&ClutterMap> {
        self.clutter.as_ref()
    }

    /// The surfaces.
    pub fn surfaces(&self) -> &[Surface] {
        &self.surfaces
    }

    /// The point reflectors.
    pub fn points(&self) -> &[PointReflector] {
        &self.points
    }

    /// Intersections of the ray `origin + t * dir` (`dir` unit length) with surfaces for
    /// `t` in `[t_min, t_max]`, in increasing `t`, passed to `visit` until it returns false.
    pub fn cast(
        &self,
        origin: [f64; 2],
        dir: [f64; 2],
        t_min: f64,
        t_max: f64,
        visit: impl FnMut(&SurfaceHit, &Surface) -> bool,
    ) {
        cast_in(&self.surfaces, &self.grid, origin, dir, t_min, t_max, visit);
    }

    /// As [`World::cast`], over the skyline layer (nothing without one).
    pub fn cast_skyline(
        &self,
        origin: [f64; 2],
        dir: [f64; 2],
        t_min: f64,
        t_max: f64,
        visit: impl FnMut(&SurfaceHit, &Surface) -> bool,
    ) {
        if let Some(grid) = &self.skyline_grid {
            cast_in(&self.skyline, grid, origin, dir, t_min, t_max, visit);
        }
    }
    /// Two-way power transmission along the ray up to `t_max` (1 = clear line of sight).
    pub fn transmission(&self, origin: [f64; 2], dir: [f64; 2], t_min: f64, t_max: f64) -> f64 {
        let mut tr = 1.0;
        self.cast(origin, dir, t_min, t_max, |_, s| {
            let one_way = s.material.props().transmission;
            tr *= one_way * one_way;
            tr > 1e-4
        });
        if tr > 1e-4 {
            tr
        } else {
            0.0
        }
    }
}

/// Hits of a ray with `surfaces` (indexed by `grid`) in increasing `t`, until `visit`
/// returns false.
fn cast_in(
    surfaces: &[Surface],
    grid: &SegmentGrid,
    origin: [f64; 2],
    dir: [f64; 2],
    t_min: f64,
    t_max: f64,
    mut visit: impl FnMut(&SurfaceHit, &Surface) -> bool,
) {
    grid.traverse(origin, dir, t_min, t_max, |ids, lo, hi, buf| {
        buf.clear();
        for &id in ids {
            if let Some(h) = intersect(&surfaces[id as usize], id, origin, dir) {
                if h.t >= lo && h.t < hi {
                    buf.push(h);
                }
            }
        }
        buf.sort_by(|a, b| a.t.total_cmp(&b.t));
        for h in buf.iter() {
            if !visit(h, &surfaces[h.surface as usize]) {
                return false;
            }
        }
        true
    });
}

/// Ray / surface intersection (`dir` unit length), nearest positive `t`.
pub(crate) fn intersect(s: &Surface, id: u32, o: [f64; 2], d: [f64; 2]) -> Option<SurfaceHit> {
    match s.shape {
        Shape::Segment { a, b } => {
            let e = [b[0] - a[0], b[1] - a[1]];
            let denom = d[0] * e[1] - d[1] * e[0];
            if denom.abs() < 1e-12 {
                return None;
            }
            let w = [a[0] - o[0], a[1] - o[1]];
            let t = (w[0] * e[1] - w[1] * e[0]) / denom;
            let u = (w[0] * d[1] - w[1] * d[0]) / denom;
            if t <= 1e-9 || !(0.0..=1.0).contains(&u) {
                return None;
            }
            let len = e[0].hypot(e[1]);
            let mut n = [-e[1] / len, e[0] / len];
            let c = n[0] * d[0] + n[1] * d[1];
            if c > 0.0 {
                n = [-n[0], -n[1]];
            }
            let away = if e[0] * d[0] + e[1] * d[1] > 0.0 {
                1.0 - u
            } else {
                u
            };
            Some(SurfaceHit {
                t,
                cos_incidence: c.abs(),
                surface: id,
                normal: n,
                remaining_m: away * len,
            })
        }
        Shape::Circle { centre, radius } => {
            let w = [o[0] - centre[0], o[1] - centre[1]];
            let b = w[0] * d[0] + w[1] * d[1];
            let c = w[0] * w[0] + w[1] * w[1] - radius * radius;
            let disc = b * b - c;
            if disc < 0.0 {
                return None;
            }
            let sq = disc.sqrt();
            let t = if -b - sq > 1e-9 { -b - sq } else { -b + sq };
            if t <= 1e-9 {
                return None;
            }
            let p = [o[0] + t * d[0] - centre[0], o[1] + t * d[1] - centre[1]];
            let n = [p[0] / radius, p[1] / radius];
            Some(SurfaceHit {
                t,
                cos_incidence: (n[0] * d[0] + n[1] * d[1]).abs(),
                surface: id,
                normal: n,
                remaining_m: radius,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(a: [f64; 2], b: [f64; 2]) -> Surface {
        Surface {
            shape: Shape::Segment { a, b },
            material: Material::Concrete,
        }
    }

    #[test]
    fn cast_finds_hits_in_order_and_stops() {
        let w = World::from_parts(
            vec![
                wall([20.0, -5.0], [20.0, 5.0]),
                wall([10.0, -5.0], [10.0, 5.0]),
                Surface {
                    shape: Shape::Circle {
                        centre: [5.0, 0.0],
                        radius: 0.5,
                    },
                    material: Material::Vegetation,
                },
            ],
            vec![],
            4.0,
        );
        let mut ts = Vec::new();
        w.cast([0.0, 0.0], [1.0, 0.0], 0.0, 100.0, |h, _| {
            ts.push(h.t);
            true
        });
        assert_eq!(ts.len(), 3);
        assert!(
            (ts[0] - 4.5).abs() < 1e-9
                && (ts[1] - 10.0).abs() < 1e-9
                && (ts[2] - 20.0).abs() < 1e-9
        );
        // two-way through one bush
        let tr = w.transmission([0.0, 0.0], [1.0, 0.0], 0.0, 8.0);
        let one_way = Material::Vegetation.props().transmission;
        assert!((tr - one_way * one_way).abs() < 1e-9 && tr < 1.0, "{tr}");
        assert_eq!(w.transmission([0.0, 0.0], [1.0, 0.0], 0.0, 15.0), 0.0);
        // a ray missing everything
        let mut n = 0;
        w.cast([0.0, 0.0], [0.0, 1.0], 0.0, 100.0, |_, _| {
            n += 1;
            true
        });
        assert_eq!(n, 0);
    }

    #[test]
    fn sight_line_rises_over_opaque_structure_only() {
        let hedge = Surface {
            shape: Shape::Segment {
                a: [5.0, -5.0],
                b: [5.0, 5.0],
            },
            material: Material::Vegetation,
        };
        let w = World::from_parts(
            vec![
                hedge,
                wall([10.0, -5.0], [10.0, 5.0]),
                wall([40.0, -5.0], [40.0, 5.0]),
            ],
            vec![],
            4.0,
        );
        // no heights: nothing hides anything
        let mut line = Vec::new();
        w.sight_line([0.0, 0.0], [1.0, 0.0], 0.0, 100.0, 2.0, 1e9, &mut line);
        assert!(line.is_empty());
        let w = w.with_heights(Heights {
            surfaces: vec![3.0, 7.0, 20.0],
            skyline: vec![],
            points: vec![],
        });
        w.sight_line([0.0, 0.0], [1.0, 0.0], 0.0, 100.0, 2.0, 1e9, &mut line);
        // the hedge is transparent; the 7 m wall at 10 m gives slope 0.5, the 20 m one at
        // 40 m only 0.45: the line stays at 0.5
        assert_eq!(line, vec![(10.0, 0.5)]);
        let h = w.horizon_slope([0.0, 0.0], [1.0, 0.0], 0.0, 100.0, 2.0);
        assert_eq!(h, 0.5);
        // stops once nothing rising 4 m could clear it
        line.clear();
        w.sight_line([0.0, 0.0], [1.0, 0.0], 0.0, 100.0, 2.0, 4.0, &mut line);
        assert_eq!(line, vec![(10.0, 0.5)]);
    }

    #[test]
    fn lambert_gain_fades_faster_at_grazing_incidence() {
        let m = Material::Concrete;
        assert!((m.incidence_gain_lambert(1.0, 3.0) - 1.0).abs() < 1e-12);
        assert!(m.incidence_gain_lambert(0.1, 3.0) < 0.01 * m.incidence_gain(0.1));
    }

    #[test]
    fn incidence_gain_is_one_at_normal_and_falls_off() {
        for m in [Material::Concrete, Material::Metal, Material::Vegetation] {
            assert!((m.incidence_gain(1.0) - 1.0).abs() < 1e-12);
            assert!(m.incidence_gain(0.3) < m.incidence_gain(0.9));
        }
    }
}
