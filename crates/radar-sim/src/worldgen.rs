//! Procedural generation of the static world along a route's roads.
//!
//! Along each side of every road, stretches of frontage alternate between urban facades
//! (buildings with driveway gaps, side walls visible through the gaps), residential plots
//! (fences or hedges in front, houses behind, trees), and open land (parks, car parks:
//! little structure). Poles and signs line the kerbs, parked cars fill some kerbs, weak
//! clutter is scattered near the road, and background buildings fill the blocks behind.
//! Nothing is placed within the road corridor of any road (so junctions and crossings stay
//! open), and nothing overlaps what is already there (so a re-driven street keeps its
//! structure): the world is consistent on every revisit.

use rand::Rng;
use std::collections::HashMap;

use crate::clutter::ClutterMap;
use crate::config::{FacadeConfig, HeightConfig, WorldConfig, WorldModel};
use crate::rng;
use crate::route::{Polyline, Route};
use crate::world::{Heights, Material, PointReflector, Shape, Surface, World};

/// Half-width of the road corridor kept free of static structure, metres (room for the
/// oncoming lane at +3.5 m and the cars parked at 5.4 m outside it).
pub const ROAD_CLEARANCE_M: f64 = 4.4;

/// Generates the world for `route` (deterministic in `seed`).
pub fn generate(config: &WorldConfig, route: &Route, seed: u64) -> World {
    generate_for_day(config, route, seed, seed, 0.0)
}

/// The world of `world_seed` on the day `day_seed`: everything as [`generate`] makes it,
/// except that when the two seeds differ each parked car is absent with probability
/// `parked_car_churn` (drawn from `day_seed` and the car's position, so independent of the
/// order of generation). Removing cars after generation keeps the rest of the world
/// (which never overlaps them) exactly the same on every day.
pub fn generate_for_day(
    config: &WorldConfig,
    route: &Route,
    world_seed: u64,
    day_seed: u64,
    parked_car_churn: f64,
) -> World {
    let seed = world_seed;
    let mut g = Generator {
        cfg: config,
        roads: RoadIndex::new(route),
        occupied: HashMap::new(),
        next_group: 0,
        surfaces: Vec::new(),
        points: Vec::new(),
        point_heights: Vec::new(),
        point_facings: Vec::new(),
        point_protrusions: Vec::new(),
        forecourts: Vec::new(),
        skyline: Vec::new(),
        skyline_heights: Vec::new(),
        seed,
        parked: Vec::new(),
    };
    for (ri, road) in route.roads.iter().enumerate() {
        for (si, side) in [1.0f64, -1.0].into_iter().enumerate() {
            let mut rng = rng::stream(seed, rng::tag::WORLD, (ri * 2 + si) as u64);
            g.frontage(road, side, &mut rng);
        }
    }
    let mut rng = rng::stream(seed, rng::tag::WORLD, 1_000_000);
    g.background(route, &mut rng);
    if day_seed != world_seed && parked_car_churn > 0.0 {
        g.remove_moved_cars(day_seed, parked_car_churn);
    }
    let heights = (config.world_model >= WorldModel::V3).then(|| Heights {
        surfaces: g
            .surfaces
            .iter()
            .map(|s| surface_height(&config.heights, s, seed))
            .collect(),
        skyline: g.skyline_heights.clone(),
        points: g.point_heights.clone(),
    });
    let mut facings = std::mem::take(&mut g.point_facings);
    facings.resize(g.points.len(), [0.0; 2]);
    let mut protrusions = std::mem::take(&mut g.point_protrusions);
    protrusions.resize(g.points.len(), 0.0);
    let mut world = World::from_parts(g.surfaces, g.points, config.grid_cell_m)
        .with_skyline(g.skyline, config.grid_cell_m);
    if let Some(h) = heights {
        // v3: facade details know which way their facade faces (they hide each other
        // along it at grazing incidence, see FacadeConfig::detail_shadow_grazing_deg)
        // and its protrusions, which stay lit there (FacadeConfig::protrusion_spacing_m)
        world = world
            .with_heights(h)
            .with_point_facings(facings)
            .with_point_protrusions(protrusions);
    }
    if config.ground_clutter <= 0.0 {
        return world;
    }
    let (lo, hi) = route.bounds();
    let margin = 180.0;
    let mut road_points: Vec<[f64; 2]> = route
        .path
        .resample(1.0)
        .into_iter()
        .map(|(p, _)| p)
        .collect();
    for r in &route.roads {
        road_points.extend(r.resample(1.0).into_iter().map(|(p, _)| p));
    }
    let mut map = ClutterMap::generate(
        [lo[0] - margin, lo[1] - margin],
        [hi[0] + margin, hi[1] + margin],
        &road_points,
        if config.world_model >= WorldModel::V3 {
            config.heights.paved_half_width_m
        } else {
            ROAD_CLEARANCE_M
        },
        seed,
    );
    if config.world_model >= WorldModel::V3 && config.heights.paved_forecourts {
        // v3: in front of urban facades the pavement runs up to the building line
        for q in &g.forecourts {
            map.clear_quad(*q);
        }
    }
    world.with_clutter(map)
}

/// Height of a ground-level surface (world model v3), metres: opaque structure
/// (facades, houses, blocks) gets a height in `building_height_m` drawn from `seed` and
/// its geometry (so a building's height is the same on every day, whichever parked cars
/// are there), everything else `low_height_m`.
fn surface_height(cfg: &HeightConfig, s: &Surface, seed: u64) -> f32 {
    let t = s.material.props().transmission;
    if t * t >= 0.5 {
        return cfg.low_height_m as f32;
    }
    let key = match s.shape {
        Shape::Segment { a, b } => {
            // both ends rounded to 2 m: the pieces of one facade mostly share a height
            let q = |v: f64| ((v / 2.0).round() as i64) as u64;
            q(a[0]) ^ q(a[1]).rotate_left(16) ^ q(b[0]).rotate_left(32) ^ q(b[1]).rotate_left(48)
        }
        Shape::Circle { centre, .. } => {
            ((centre[0] * 10.0).round() as i64 as u64)
                ^ ((centre[1] * 10.0).round() as i64 as u64).rotate_left(32)
        }
    };
    let u = (rng::mix(seed ^ rng::mix(key ^ 0x6865_6967)) >> 11) as f64 / (1u64 << 53) as f64;
    let [lo, hi] = cfg.building_height_m;
    (lo + u * (hi - lo)) as f32
}

/// Road centre-line points in a hash of 10 m cells, for clearance queries.
struct RoadIndex {
    cells: HashMap<(i32, i32), Vec<[f64; 2]>>,
}

const ROAD_CELL: f64 = 10.0;

impl RoadIndex {
    fn new(route: &Route) -> Self {
        let mut cells: HashMap<(i32, i32), Vec<[f64; 2]>> = HashMap::new();
        let mut add = |line: &Polyline| {
            for (p, _) in line.resample(1.0) {
                let key = (
                    (p[0] / ROAD_CELL).floor() as i32,
                    (p[1] / ROAD_CELL).floor() as i32,
                );
                cells.entry(key).or_default().push(p);
            }
        };
        for r in &route.roads {
            add(r);
        }
        add(&route.path);
        RoadIndex { cells }
    }

    /// Whether `p` is at least `clearance` metres (<= 10) from every road point.
    fn clear(&self, p: [f64; 2], clearance: f64) -> bool {
        let (cx, cy) = (
            (p[0] / ROAD_CELL).floor() as i32,
            (p[1] / ROAD_CELL).floor() as i32,
        );
        for dy in -1..=1 {
            for dx in -1..=1 {
                if let Some(v) = self.cells.get(&(cx + dx, cy + dy)) {
                    if v.iter()
                        .any(|q| (q[0] - p[0]).hypot(q[1] - p[1]) < clearance)
                    {
                        return false;
                    }
                }
            }
        }
        true
    }
}

struct Generator<'a> {
    cfg: &'a WorldConfig,
    roads: RoadIndex,
    /// Occupied 1 m cells and the group that occupies them.
    occupied: HashMap<(i32, i32), u32>,
    next_group: u32,
    surfaces: Vec<Surface>,
    points: Vec<PointReflector>,
    /// Skyline surfaces (v2: upper storeys seen over the first row).
    skyline: Vec<Surface>,
    /// Height of each skyline surface's building, metres (v3).
    skyline_heights: Vec<f32>,
    /// Height of each point reflector, metres (v3: elevated ones; 0 at street level).
    point_heights: Vec<f32>,
    /// Outward facade normal of each point reflector (facade details; `[0, 0]` for
    /// free-standing ones); may be shorter than `points` (the rest are free-standing).
    point_facings: Vec<[f32; 2]>,
    /// Depth over facade run of each point that is a facade protrusion (v3), 0 for the
    /// rest; may be shorter than `points` (the rest are not protrusions).
    point_protrusions: Vec<f32>,
    /// The ground between each urban facade piece and its road's centre line (v3: paved),
    /// corners in order.
    forecourts: Vec<[[f64; 2]; 4]>,
    seed: u64,
    /// Parked cars placed: their surface and point index ranges and their centre.
    parked: Vec<ParkedCar>,
}

/// Where one parked car's geometry lies in the generator's lists.
struct ParkedCar {
    surfaces: std::ops::Range<usize>,
    points: std::ops::Range<usize>,
    centre: [f64; 2],
}

/// A district of the v2 world model: what kind of frontage a street has there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum District {
    /// Dense centre: long continuous facades, few gaps, tall buildings behind.
    Centre,
    /// Residential: front gardens, fences and hedges, houses, trees.
    Residential,
    /// Open space: parks, playing fields, car parks; little structure.
    Open,
}

impl District {
    /// (facade, open) fractions of frontage in this district (the rest residential).
    fn fractions(self) -> (f64, f64) {
        match self {
            District::Centre => (0.85, 0.03),
            District::Residential => (0.3, 0.1),
            District::Open => (0.1, 0.6),
        }
    }
}

/// The v2 district at world point `p` (metres): smooth value noise over cells of
/// `scale_m`, deterministic in `seed`; about 40 % centre, 40 % residential, 20 % open.
pub fn district_at(p: [f64; 2], scale_m: f64, seed: u64) -> District {
    let (fx, fy) = (p[0] / scale_m, p[1] / scale_m);
    let (ix, iy) = (fx.floor(), fy.floor());
    let (u, v) = (fx - ix, fy - iy);
    let h = |a: f64, b: f64| -> f64 {
        let k = ((a as i64 as u64) << 32) ^ (b as i64 as u64 & 0xffff_ffff);
        (rng::mix(seed ^ rng::mix(k ^ 0xd157_41c7)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let (su, sv) = (u * u * (3.0 - 2.0 * u), v * v * (3.0 - 2.0 * v));
    let top = h(ix, iy) * (1.0 - su) + h(ix + 1.0, iy) * su;
    let bot = h(ix, iy + 1.0) * (1.0 - su) + h(ix + 1.0, iy + 1.0) * su;
    let c = top * (1.0 - sv) + bot * sv;
    // the bilinear mix of uniform values concentrates near 0.5
    if c > 0.52 {
        District::Centre
    } else if c > 0.33 {
        District::Residential
    } else {
        District::Open
    }
}

/// A structure proposed for placement: surfaces, point reflectors, the footprint to test.
#[derive(Default)]
struct Proposal {
    surfaces: Vec<Surface>,
    points: Vec<PointReflector>,
    /// Outward unit normal of the facade each point sits on (facade details), `[0, 0]` for
    /// free-standing points; may be shorter than `points` (the rest are free-standing).
    point_facings: Vec<[f32; 2]>,
    /// Depth over facade run of each point that is a facade protrusion (v3), 0 for the
    /// rest; may be shorter than `points`.
    point_protrusions: Vec<f32>,
    /// Ground between facade pieces and their road's centre line, corners in order.
    forecourts: Vec<[[f64; 2]; 4]>,
    /// Footprint sample points (outline and interior), metres.
    footprint: Vec<[f64; 2]>,
}

/// Facade details along a line: offset `out` metres towards the viewer side, spacing
/// range (metres) and log-uniform radar cross-section range.
#[derive(Clone, Copy)]
struct Details {
    out: f64,
    spacing: (f64, f64),
    rcs: (f64, f64),
}

const OCC_CELL: f64 = 1.0;

/// Height of a parked car's details (wheels, number plates, mirrors), metres (v3).
const CAR_DETAIL_HEIGHT_M: f32 = 0.7;

fn occ_key(p: [f64; 2]) -> (i32, i32) {
    (
        (p[0] / OCC_CELL).floor() as i32,
        (p[1] / OCC_CELL).floor() as i32,
    )
}

impl Proposal {
    fn segment(&mut self, a: [f64; 2], b: [f64; 2], material: Material) {
        self.surfaces.push(Surface {
            shape: Shape::Segment { a, b },
            material,
        });
        let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.5).ceil().max(1.0) as usize;
        for k in 0..=n {
            let u = k as f64 / n as f64;
            self.footprint
                .push([a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])]);
        }
    }

    fn circle(&mut self, centre: [f64; 2], radius: f64, material: Material) {
        self.surfaces.push(Surface {
            shape: Shape::Circle { centre, radius },
            material,
        });
        self.footprint.push(centre);
    }

    /// Facade details (window recesses, ledges, pipes, wheels, posts): point reflectors every
    /// `spacing` metres (range) along `a`-`b`, `out` metres off the line on the side of
    /// `towards`, with log-uniform radar cross-sections in `rcs`.
    fn details(
        &mut self,
        a: [f64; 2],
        b: [f64; 2],
        towards: [f64; 2],
        spec: Details,
        rng: &mut impl Rng,
    ) {
        let Details { out, spacing, rcs } = spec;
        let e = [b[0] - a[0], b[1] - a[1]];
        let len = e[0].hypot(e[1]);
        if len < 1e-6 {
            return;
        }
        let mut n = [-e[1] / len, e[0] / len];
        let mid = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
        if n[0] * (towards[0] - mid[0]) + n[1] * (towards[1] - mid[1]) < 0.0 {
            n = [-n[0], -n[1]];
        }
        let mut t = rng.gen_range(0.0..spacing.1);
        while t < len {
            let u = t / len;
            let position = [a[0] + u * e[0] + out * n[0], a[1] + u * e[1] + out * n[1]];
            let r = (rng.gen_range(rcs.0.ln()..rcs.1.ln())).exp();
            self.point_facings.resize(self.points.len(), [0.0; 2]);
            self.point_facings.push([n[0] as f32, n[1] as f32]);
            self.points.push(PointReflector {
                position,
                rcs: r,
                elevated: false,
            });
            t += rng.gen_range(spacing.0..spacing.1);
        }
    }

    /// Facade protrusions (world model v3: pilasters, downpipes, bays, fascias, signs on
    /// brackets) along the facade `a`-`b`, on the side of `towards`, spaced, deep and as
    /// strong as `cfg` says ([`FacadeConfig::protrusion_spacing_m`]); each is a point
    /// reflector with its facade's normal and its depth over the mean facade run on either
    /// side of it (what hides it at grazing incidence).
    fn protrusions(
        &mut self,
        a: [f64; 2],
        b: [f64; 2],
        towards: [f64; 2],
        cfg: &FacadeConfig,
        rng: &mut impl Rng,
    ) {
        let [s0, s1] = cfg.protrusion_spacing_m;
        let e = [b[0] - a[0], b[1] - a[1]];
        let len = e[0].hypot(e[1]);
        if s1 <= 0.0 || len < 1e-6 {
            return;
        }
        let mut n = [-e[1] / len, e[0] / len];
        let mid = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
        if n[0] * (towards[0] - mid[0]) + n[1] * (towards[1] - mid[1]) < 0.0 {
            n = [-n[0], -n[1]];
        }
        let mut at = Vec::new();
        let mut t = rng.gen_range(0.0..s1);
        while t < len {
            at.push(t);
            t += rng.gen_range(s0..=s1);
        }
        for (k, &t) in at.iter().enumerate() {
            // the facade runs to the neighbouring protrusions (or the facade's ends)
            let before = if k > 0 { t - at[k - 1] } else { t.max(s0) };
            let after = at.get(k + 1).map_or((len - t).max(s0), |&u| u - t);
            let depth = rng.gen_range(cfg.protrusion_depth_m[0]..=cfg.protrusion_depth_m[1]);
            let [r0, r1] = cfg.protrusion_rcs;
            let rcs = rng.gen_range(r0.ln()..=r1.ln()).exp();
            let u = t / len;
            let position = [a[0] + u * e[0] + 0.25 * n[0], a[1] + u * e[1] + 0.25 * n[1]];
            self.point_facings.resize(self.points.len(), [0.0; 2]);
            self.point_protrusions.resize(self.points.len(), 0.0);
            self.point_facings.push([n[0] as f32, n[1] as f32]);
            self.point_protrusions
                .push((depth / (0.5 * (before + after))).min(1.0) as f32);
            self.points.push(PointReflector {
                position,
                rcs,
                elevated: false,
            });
        }
    }

    /// Details on the outside of all four sides of a box.
    fn box_details(
        &mut self,
        c: [[f64; 2]; 4],
        spacing: (f64, f64),
        rcs: (f64, f64),
        rng: &mut impl Rng,
    ) {
        let centre = [
            0.25 * (c[0][0] + c[1][0] + c[2][0] + c[3][0]),
            0.25 * (c[0][1] + c[1][1] + c[2][1] + c[3][1]),
        ];
        for k in 0..4 {
            let (a, b) = (c[k], c[(k + 1) % 4]);
            let mid = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
            let away = [2.0 * mid[0] - centre[0], 2.0 * mid[1] - centre[1]];
            let spec = Details {
                out: 0.25,
                spacing,
                rcs,
            };
            self.details(a, b, away, spec, rng);
        }
    }

    /// A closed box with corners in order; the interior joins the footprint.
    fn closed_box(&mut self, c: [[f64; 2]; 4], front: Material, sides: Material) {
        for k in 0..4 {
            let m = if k == 0 { front } else { sides };
            self.segment(c[k], c[(k + 1) % 4], m);
        }
        let (e1, e2) = (
            [c[1][0] - c[0][0], c[1][1] - c[0][1]],
            [c[3][0] - c[0][0], c[3][1] - c[0][1]],
        );
        let n1 = (e1[0].hypot(e1[1]) / 0.8).ceil() as usize;
        let n2 = (e2[0].hypot(e2[1]) / 0.8).ceil() as usize;
        for i in 0..=n1 {
            for j in 0..=n2 {
                let (u, v) = (i as f64 / n1.max(1) as f64, j as f64 / n2.max(1) as f64);
                self.footprint.push([
                    c[0][0] + u * e1[0] + v * e2[0],
                    c[0][1] + u * e1[1] + v * e2[1],
                ]);
            }
        }
    }
}

/// Position at arc length `s` and lateral offset `off` (along the side normal) of a road.
fn local(road: &Polyline, s: f64, off: f64, side: f64) -> [f64; 2] {
    let (p, h) = road.at(s);
    let n = [-h.sin() * side, h.cos() * side];
    [p[0] + off * n[0], p[1] + off * n[1]]
}

/// Oriented box corners: centre, heading, length (along heading), width.
fn box_corners(c: [f64; 2], h: f64, len: f64, wid: f64) -> [[f64; 2]; 4] {
    let (u, v) = ([h.cos(), h.sin()], [-h.sin(), h.cos()]);
    let (a, b) = (0.5 * len, 0.5 * wid);
    [
        [c[0] + a * u[0] - b * v[0], c[1] + a * u[1] - b * v[1]],
        [c[0] + a * u[0] + b * v[0], c[1] + a * u[1] + b * v[1]],
        [c[0] - a * u[0] + b * v[0], c[1] - a * u[1] + b * v[1]],
        [c[0] - a * u[0] - b * v[0], c[1] - a * u[1] - b * v[1]],
    ]
}

/// The shape of an urban building along a road: front setback `d` and `depth` (metres),
/// front material, and the number of front pieces (small protrusions between them).
#[derive(Clone, Copy)]
struct FacadeSpec {
    d: f64,
    depth: f64,
    front: Material,
    pieces: usize,
    /// RCS gain of the facade details (v3 [`crate::config::FacadeConfig`]; 1 before).
    detail_gain: f64,
}

/// An urban building from arc length `s` to `s + w` along `road` on `side`: a front facade
/// in `pieces` parts joined by short stubs, with facade details, and closed sides and back.
fn facade_building(
    road: &Polyline,
    side: f64,
    s: f64,
    w: f64,
    spec: FacadeSpec,
    rng: &mut impl Rng,
    protrusions: Option<(&FacadeConfig, &mut rand_pcg::Pcg64Mcg)>,
) -> Proposal {
    let mut protrusions = protrusions;
    let FacadeSpec {
        d,
        depth,
        front,
        pieces,
        detail_gain,
    } = spec;
    let sides = if front == Material::Glass {
        Material::Concrete
    } else {
        front
    };
    let mut p = Proposal::default();
    let mut prev: Option<[f64; 2]> = None;
    let mut first = [0.0; 2];
    for k in 0..pieces {
        let sa = s + w * k as f64 / pieces as f64;
        let sb = s + w * (k + 1) as f64 / pieces as f64;
        let dk = d + rng.gen_range(-0.5..0.5);
        let a = local(road, sa, dk, side);
        let b = local(road, sb, dk, side);
        if let Some(q) = prev {
            p.segment(q, a, sides);
        } else {
            first = a;
        }
        p.segment(a, b, front);
        p.forecourts
            .push([a, b, local(road, sb, 0.0, side), local(road, sa, 0.0, side)]);
        let road_side = local(road, 0.5 * (sa + sb), 0.0, side);
        let spec = Details {
            out: 0.25,
            spacing: (0.6, 2.0),
            rcs: (0.1 * detail_gain, 3.0 * detail_gain),
        };
        p.details(a, b, road_side, spec, rng);
        if let Some((cfg, prng)) = protrusions.as_mut() {
            p.protrusions(a, b, road_side, cfg, &mut **prng);
        }
        prev = Some(b);
    }
    let last = prev.unwrap_or(first);
    let back_a = local(road, s, d + depth, side);
    let back_b = local(road, s + w, d + depth, side);
    p.segment(last, back_b, sides);
    p.segment(back_b, back_a, sides);
    p.segment(back_a, first, sides);
    // interior footprint
    for i in 0..=(w as usize) {
        for j in 0..=(depth as usize) {
            p.footprint
                .push(local(road, s + i as f64, d + 0.5 + j as f64, side));
        }
    }
    p
}

enum Zone {
    Urban,
    Residential,
    Open,
}

impl Generator<'_> {
    /// RCS gain of buildings' facade details: v3's [`crate::config::FacadeConfig`], else 1.
    fn detail_gain(&self) -> f64 {
        if self.cfg.world_model >= WorldModel::V3 {
            self.cfg.facades.detail_rcs_gain
        } else {
            1.0
        }
    }

    /// Places `p` if its footprint is clear of roads and of everything placed before by
    /// other groups (structures of one group, e.g. a terrace of buildings, may touch).
    fn place(&mut self, p: Proposal, clearance: f64, exclusive: bool) -> bool {
        self.place_in_group(p, clearance, exclusive, u32::MAX)
    }

    fn place_in_group(&mut self, p: Proposal, clearance: f64, exclusive: bool, group: u32) -> bool {
        if p.footprint.iter().any(|&q| !self.roads.clear(q, clearance)) {
            return false;
        }
        let taken = |g: Option<&u32>| g.is_some_and(|&g| g != group || group == u32::MAX);
        if p.footprint
            .iter()
            .any(|&q| taken(self.occupied.get(&occ_key(q))))
        {
            return false;
        }
        if exclusive {
            for &q in &p.footprint {
                let (kx, ky) = occ_key(q);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        self.occupied.entry((kx + dx, ky + dy)).or_insert(group);
                    }
                }
            }
        }
        self.surfaces.extend(p.surfaces);
        self.forecourts.extend(p.forecourts);
        self.point_heights
            .resize(self.points.len() + p.points.len(), 0.0);
        let mut facings = p.point_facings;
        facings.resize(p.points.len(), [0.0; 2]);
        self.point_facings.resize(self.points.len(), [0.0; 2]);
        self.point_facings.extend(facings);
        let mut protrusions = p.point_protrusions;
        protrusions.resize(p.points.len(), 0.0);
        self.point_protrusions.resize(self.points.len(), 0.0);
        self.point_protrusions.extend(protrusions);
        self.points.extend(p.points);
        true
    }

    fn frontage(&mut self, road: &Polyline, side: f64, rng: &mut impl Rng) {
        let len = road.length();
        let cfg = self.cfg;
        let mut s = 0.0;
        let v2 = cfg.world_model >= WorldModel::V2;
        while s < len {
            let district =
                v2.then(|| district_at(local(road, s, 0.0, side), cfg.district_scale_m, self.seed));
            let zone_len = match district {
                Some(District::Centre) => rng.gen_range(40.0..160.0f64),
                _ => rng.gen_range(25.0..90.0f64),
            }
            .min(len - s);
            let u: f64 = rng.gen();
            let (facade, open) =
                district.map_or((cfg.facade_fraction, cfg.open_fraction), |d| d.fractions());
            let zone = if u < facade {
                Zone::Urban
            } else if u < facade + open {
                Zone::Open
            } else {
                Zone::Residential
            };
            match zone {
                Zone::Urban => self.urban(road, side, s, s + zone_len, rng),
                Zone::Residential => self.residential(road, side, s, s + zone_len, rng),
                Zone::Open => self.open(road, side, s, s + zone_len, rng),
            }
            // v2: fewer parked cars (v1's kerbs were brighter than the real street's)
            let parked = if v2 {
                0.4 * cfg.parked_car_fraction
            } else {
                cfg.parked_car_fraction
            };
            if !matches!(zone, Zone::Open) && rng.gen::<f64>() < parked {
                self.parked_cars(road, side, s, s + zone_len, rng);
            }
            self.clutter(road, side, s, s + zone_len, rng);
            s += zone_len;
        }
        // poles and signs along the kerb
        let mut s = rng.gen_range(0.0..cfg.pole_spacing_m);
        while s < len {
            let off = rng.gen_range(5.0..6.5);
            let pos = local(road, s, off, side);
            let sign = rng.gen::<f64>() < 0.25;
            let rcs = if cfg.world_model >= WorldModel::V2 {
                // v2: signs, lamp posts, bollards, railings' corners: log-uniform,
                // a heavy tail of large metal signs
                let (lo, hi): (f64, f64) = if sign { (1.5, 15.0) } else { (0.4, 4.0) };
                rng.gen_range(lo.ln()..hi.ln()).exp()
            } else if sign {
                rng.gen_range(1.5..4.0)
            } else {
                rng.gen_range(0.6..1.8)
            };
            let mut p = Proposal::default();
            p.points.push(PointReflector {
                position: pos,
                rcs,
                elevated: false,
            });
            p.footprint.push(pos);
            self.place(p, ROAD_CLEARANCE_M, false);
            s += cfg.pole_spacing_m * rng.gen_range(0.5..1.5);
        }
    }

    fn urban(&mut self, road: &Polyline, side: f64, s0: f64, s1: f64, rng: &mut impl Rng) {
        let [dmin, dmax] = self.cfg.facade_setback_m;
        let group = self.next_group;
        self.next_group += 1;
        // v3: the facades' protrusions, from a stream of their own (the rest of the world
        // is drawn as before them)
        let mut prot = (self.cfg.world_model >= WorldModel::V3)
            .then(|| rng::stream(self.seed, rng::tag::PROTRUSION, group as u64));
        let facades = self.cfg.facades.clone();
        let mut s = s0;
        let base = rng.gen_range(dmin..=dmax);
        while s < s1 - 4.0 {
            let w = rng.gen_range(8.0..28.0f64).min(s1 - s);
            let d = (base + rng.gen_range(-1.5..1.5f64)).max(dmin);
            let depth = rng.gen_range(8.0..16.0);
            let front = match rng.gen_range(0..10) {
                0..=3 => Material::Brick,
                4..=7 => Material::Concrete,
                _ => Material::Glass,
            };
            let spec = FacadeSpec {
                d,
                depth,
                front,
                pieces: rng.gen_range(1..=3usize),
                detail_gain: self.detail_gain(),
            };
            // near junctions and other plots the full building may not fit: a shallower
            // one, then half-width ones (corner buildings), keep the frontage continuous
            let placed = [(s, w, depth), (s, w, 6.0)]
                .into_iter()
                .any(|(sa, wa, da)| {
                    let p = facade_building(
                        road,
                        side,
                        sa,
                        wa,
                        FacadeSpec { depth: da, ..spec },
                        rng,
                        prot.as_mut().map(|r| (&facades, r)),
                    );
                    self.place_in_group(p, ROAD_CLEARANCE_M + 1.0, true, group)
                });
            if !placed && w >= 8.0 {
                for sa in [s, s + 0.5 * w] {
                    let p = facade_building(
                        road,
                        side,
                        sa,
                        0.5 * w,
                        FacadeSpec { depth: 6.0, ..spec },
                        rng,
                        prot.as_mut().map(|r| (&facades, r)),
                    );
                    self.place_in_group(p, ROAD_CLEARANCE_M + 1.0, true, group);
                }
            }
            s += w;
            // driveway or alley gap (v2: terraces are more continuous)
            let gap = if self.cfg.world_model >= WorldModel::V2 {
                0.1
            } else {
                0.25
            };
            if rng.gen::<f64>() < gap {
                s += rng.gen_range(3.0..8.0);
            } else {
                s += rng.gen_range(0.0..0.6);
            }
        }
    }

    fn residential(&mut self, road: &Polyline, side: f64, s0: f64, s1: f64, rng: &mut impl Rng) {
        // front boundary: fence, hedge or low wall, with gates
        let kind = rng.gen_range(0..3);
        let off = rng.gen_range(5.6..7.0);
        let mut s = s0;
        while s < s1 - 2.0 {
            let run = rng.gen_range(6.0..18.0f64).min(s1 - s);
            let mut p = Proposal::default();
            match kind {
                0 | 1 => {
                    let m = if kind == 0 {
                        Material::Wood
                    } else {
                        Material::Brick
                    };
                    let n = (run / 3.0).ceil() as usize;
                    for k in 0..n {
                        let a = local(road, s + run * k as f64 / n as f64, off, side);
                        let b = local(road, s + run * (k + 1) as f64 / n as f64, off, side);
                        p.segment(a, b, m);
                    }
                }
                _ => {
                    let mut t = s;
                    while t < s + run {
                        let c = local(road, t, off + rng.gen_range(0.0..0.8), side);
                        p.circle(c, rng.gen_range(0.4..0.7), Material::Vegetation);
                        t += rng.gen_range(0.5..0.9);
                    }
                }
            }
            self.place(p, ROAD_CLEARANCE_M, true);
            s += run + rng.gen_range(2.5..4.0); // gate / driveway
        }
        // houses behind
        let mut s = s0 + rng.gen_range(0.0..4.0);
        while s < s1 - 6.0 {
            let w = rng.gen_range(7.0..12.0f64).min(s1 - s);
            let d = rng.gen_range(11.0..17.0);
            let depth = rng.gen_range(7.0..11.0);
            let (c, h) = {
                let (_, h) = road.at(s + 0.5 * w);
                (local(road, s + 0.5 * w, d + 0.5 * depth, side), h)
            };
            let m = if rng.gen::<bool>() {
                Material::Brick
            } else {
                Material::Concrete
            };
            let mut p = Proposal::default();
            let corners = box_corners(c, h, w, depth);
            p.closed_box(corners, m, m);
            let g = self.detail_gain();
            p.box_details(corners, (1.0, 3.0), (0.05 * g, 1.0 * g), rng);
            self.place(p, ROAD_CLEARANCE_M + 1.0, true);
            s += w + rng.gen_range(2.0..7.0);
        }
        self.trees(road, side, s0, s1, self.cfg.tree_spacing_m, rng);
    }

    fn open(&mut self, road: &Polyline, side: f64, s0: f64, s1: f64, rng: &mut impl Rng) {
        self.trees(road, side, s0, s1, 2.5 * self.cfg.tree_spacing_m, rng);
        if rng.gen::<f64>() < 0.4 {
            // a railing along the park
            let off = rng.gen_range(5.5..7.0);
            let mut p = Proposal::default();
            let n = ((s1 - s0) / 4.0).ceil().max(1.0) as usize;
            for k in 0..n {
                let a = local(road, s0 + (s1 - s0) * k as f64 / n as f64, off, side);
                let b = local(road, s0 + (s1 - s0) * (k + 1) as f64 / n as f64, off, side);
                p.surfaces.push(Surface {
                    shape: Shape::Segment { a, b },
                    material: Material::Wood,
                });
                p.footprint.push(a);
            }
            self.place(p, ROAD_CLEARANCE_M, true);
        }
    }

    fn trees(
        &mut self,
        road: &Polyline,
        side: f64,
        s0: f64,
        s1: f64,
        spacing: f64,
        rng: &mut impl Rng,
    ) {
        let mut s = s0 + rng.gen_range(0.0..spacing);
        while s < s1 {
            let off = rng.gen_range(6.5..9.0);
            let c = local(road, s, off, side);
            let mut p = Proposal::default();
            p.points.push(PointReflector {
                position: c,
                rcs: rng.gen_range(0.15..0.5),
                elevated: false,
            });
            let radius = rng.gen_range(1.5..3.0);
            let n = rng.gen_range(10..22);
            for _ in 0..n {
                let a = rng.gen_range(0.0..std::f64::consts::TAU);
                let r = radius * rng.gen::<f64>().sqrt();
                p.circle(
                    [c[0] + r * a.cos(), c[1] + r * a.sin()],
                    rng.gen_range(0.25..0.55),
                    Material::Vegetation,
                );
            }
            p.footprint.clear();
            p.footprint.push(c);
            // canopies may overhang the corridor edge: test the trunk only
            self.place(p, ROAD_CLEARANCE_M + 0.5, true);
            s += spacing * rng.gen_range(0.6..1.4);
        }
    }

    fn parked_cars(&mut self, road: &Polyline, side: f64, s0: f64, s1: f64, rng: &mut impl Rng) {
        let mut s = s0 + rng.gen_range(0.0..5.0);
        while s < s1 - 4.5 {
            if rng.gen::<f64>() < 0.75 {
                let (_, h) = road.at(s + 2.2);
                let c = local(road, s + 2.2, 5.4, side);
                let mut p = Proposal::default();
                let corners = box_corners(c, h, 4.4, 1.8);
                p.closed_box(corners, Material::Car, Material::Car);
                // wheels, wheel arches, mirrors, number plates: strong at any aspect
                p.box_details(corners, (0.8, 1.8), (0.3, 4.0), rng);
                let (s0, p0) = (self.surfaces.len(), self.points.len());
                if self.place(p, ROAD_CLEARANCE_M, true) {
                    if self.cfg.world_model >= WorldModel::V3 {
                        // v3: the details of a car (wheels, plates, mirrors) are low
                        self.point_heights[p0..].fill(CAR_DETAIL_HEIGHT_M);
                    }
                    self.parked.push(ParkedCar {
                        surfaces: s0..self.surfaces.len(),
                        points: p0..self.points.len(),
                        centre: c,
                    });
                }
            }
            s += 4.4 + rng.gen_range(0.8..3.0);
        }
    }

    /// Drops each parked car with probability `churn`, drawn from `day_seed` and the car's
    /// centre (centimetres).
    fn remove_moved_cars(&mut self, day_seed: u64, churn: f64) {
        let mut drop_surface = vec![false; self.surfaces.len()];
        let mut drop_point = vec![false; self.points.len()];
        for car in &self.parked {
            let key = ((car.centre[0] * 100.0).round() as i64 as u64)
                ^ ((car.centre[1] * 100.0).round() as i64 as u64).rotate_left(32);
            let u = (rng::mix(day_seed ^ rng::mix(key ^ 0x7061_726b)) >> 11) as f64
                / (1u64 << 53) as f64;
            if u < churn {
                drop_surface[car.surfaces.clone()].fill(true);
                drop_point[car.points.clone()].fill(true);
            }
        }
        let mut i = 0;
        self.surfaces.retain(|_| {
            i += 1;
            !drop_surface[i - 1]
        });
        let mut i = 0;
        self.points.retain(|_| {
            i += 1;
            !drop_point[i - 1]
        });
        let mut i = 0;
        self.point_heights.retain(|_| {
            i += 1;
            !drop_point[i - 1]
        });
        self.point_facings.resize(drop_point.len(), [0.0; 2]);
        let mut i = 0;
        self.point_facings.retain(|_| {
            i += 1;
            !drop_point[i - 1]
        });
        self.point_protrusions.resize(drop_point.len(), 0.0);
        let mut i = 0;
        self.point_protrusions.retain(|_| {
            i += 1;
            !drop_point[i - 1]
        });
        self.parked.clear();
    }

    fn clutter(&mut self, road: &Polyline, side: f64, s0: f64, s1: f64, rng: &mut impl Rng) {
        let area = (s1 - s0) * 20.0;
        let expected = self.cfg.clutter_density * area / 100.0;
        let n = (expected + rng.gen::<f64>()).floor() as usize;
        for _ in 0..n {
            let c = local(road, rng.gen_range(s0..s1), rng.gen_range(4.8..25.0), side);
            let mut p = Proposal::default();
            p.circle(c, rng.gen_range(0.1..0.35), Material::Clutter);
            self.place(p, ROAD_CLEARANCE_M, false);
        }
    }

    fn background(&mut self, route: &Route, rng: &mut impl Rng) {
        let (lo, hi) = route.bounds();
        let margin = 120.0;
        let (x0, x1, y0, y1) = (
            lo[0] - margin,
            hi[0] + margin,
            lo[1] - margin,
            hi[1] + margin,
        );
        let hectares = (x1 - x0) * (y1 - y0) / 1e4;
        let n = (self.cfg.background_density * hectares).round() as usize;
        for _ in 0..n {
            let c = [rng.gen_range(x0..x1), rng.gen_range(y0..y1)];
            // only within ~200 m of the route (beyond, nothing is ever seen)
            let near = route
                .path
                .resample(20.0)
                .iter()
                .any(|(q, _)| (q[0] - c[0]).hypot(q[1] - c[1]) < 200.0);
            if !near {
                continue;
            }
            let h = rng.gen_range(0.0..std::f64::consts::PI);
            let len = rng.gen_range(10.0..40.0);
            let wid = rng.gen_range(8.0..25.0);
            let m = if rng.gen::<bool>() {
                Material::Concrete
            } else {
                Material::Brick
            };
            let mut p = Proposal::default();
            let corners = box_corners(c, h, len, wid);
            p.closed_box(corners, m, m);
            let g = self.detail_gain();
            p.box_details(corners, (1.0, 3.0), (0.1 * g, 2.0 * g), rng);
            let v2 = self.cfg.world_model >= WorldModel::V2;
            let tall_share = if self.cfg.world_model >= WorldModel::V3 {
                self.cfg.heights.tall_fraction
            } else {
                self.cfg.skyline_fraction
            };
            let tall = v2 && rng.gen::<f64>() < tall_share;
            let fixtures = if tall { rng.gen_range(2..9usize) } else { 0 };
            if self.place(p, 10.0, true) && tall {
                // upper storeys above the first row, with chimneys, rooftop plant, masts
                // (v3: with the building's height, drawn only there so v2 keeps its worlds)
                let height = if self.cfg.world_model >= WorldModel::V3 {
                    let [lo, hi] = self.cfg.heights.skyline_height_m;
                    rng.gen_range(lo..=hi)
                } else {
                    0.0
                };
                for k in 0..4 {
                    self.skyline_heights.push(height as f32);
                    self.skyline.push(Surface {
                        shape: Shape::Segment {
                            a: corners[k],
                            b: corners[(k + 1) % 4],
                        },
                        material: m,
                    });
                }
                for _ in 0..fixtures {
                    let (u, v) = (rng.gen_range(-0.5..0.5), rng.gen_range(-0.5..0.5));
                    let position = [
                        c[0] + u * len * h.cos() - v * wid * h.sin(),
                        c[1] + u * len * h.sin() + v * wid * h.cos(),
                    ];
                    self.points.push(PointReflector {
                        position,
                        rcs: rng.gen_range(1.0f64.ln()..20.0f64.ln()).exp(),
                        elevated: true,
                    });
                    let above = if self.cfg.world_model >= WorldModel::V3 {
                        rng.gen_range(1.0..6.0)
                    } else {
                        0.0
                    };
                    self.point_heights.push((height + above) as f32);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RouteConfig;

    #[test]
    fn world_is_deterministic_and_keeps_roads_clear() {
        let route = Route::procedural_loop(&RouteConfig::default(), 5, 0, 1).unwrap();
        let a = generate(&WorldConfig::default(), &route, 9);
        let b = generate(&WorldConfig::default(), &route, 9);
        assert_eq!(a.surfaces(), b.surfaces());
        assert_eq!(a.points(), b.points());
        assert!(a.surfaces().len() > 500, "{} surfaces", a.surfaces().len());
        assert!(a.points().len() > 50, "{} points", a.points().len());
        // no surface crosses the driven path's corridor (sampled)
        let samples = route.path.resample(2.0);
        for s in a.surfaces() {
            if let Shape::Segment { a: p, b: q } = s.shape {
                for (c, _) in samples
                    .iter()
                    .filter(|(c, _)| (c[0] - p[0]).hypot(c[1] - p[1]) < 60.0)
                {
                    let d = crate::grid::point_segment_distance(*c, p, q);
                    assert!(
                        d > ROAD_CLEARANCE_M - 0.8,
                        "segment {p:?}-{q:?} is {d} m from the road"
                    );
                }
            }
        }
    }

    #[test]
    fn v3_facade_details_know_their_facade_and_car_details_are_low() {
        let route = Route::procedural_loop(&RouteConfig::default(), 5, 0, 1).unwrap();
        // v2 (the default before v3) knows no facades
        let v2_cfg = WorldConfig {
            world_model: WorldModel::V2,
            ..WorldConfig::default()
        };
        let v2 = generate(&v2_cfg, &route, 9);
        assert!((0..v2.points().len()).all(|i| v2.point_facing(i).is_none()));
        let cfg = WorldConfig {
            world_model: WorldModel::V3,
            ..WorldConfig::default()
        };
        let w = generate(&cfg, &route, 9);
        let h = w.heights().unwrap();
        let (mut facing, mut low) = (0, 0);
        for (i, p) in w.points().iter().enumerate() {
            if let Some(n) = w.point_facing(i) {
                facing += 1;
                assert!((n[0].hypot(n[1]) - 1.0).abs() < 1e-4, "normal {n:?}");
                assert!(!p.elevated);
            }
            if h.points[i] == CAR_DETAIL_HEIGHT_M {
                low += 1;
                assert!(w.point_facing(i).is_some(), "a car detail sits on the car");
            }
        }
        // most points are facade (and car) details; poles, signs, trunks and elevated
        // targets have no facade
        assert!(
            facing > w.points().len() / 2,
            "{facing} of {}",
            w.points().len()
        );
        assert!(facing < w.points().len());
        assert!(low > 10, "{low} car details");
        // a day with other parked cars keeps the facings aligned with the points
        let day = generate_for_day(&cfg, &route, 9, 10, 0.5);
        assert!(day.points().len() < w.points().len());
        let facing_day = (0..day.points().len())
            .filter(|&i| day.point_facing(i).is_some())
            .count();
        assert!(facing_day < facing);
    }

    #[test]
    fn v3_facade_protrusions_only_when_asked_and_on_facades() {
        let route = Route::procedural_loop(&RouteConfig::default(), 5, 0, 1).unwrap();
        let mut cfg = WorldConfig::default();
        let plain = generate(&cfg, &route, 9);
        assert!((0..plain.points().len()).all(|i| plain.point_protrusion(i).is_none()));
        cfg.facades.protrusion_spacing_m = [3.0, 9.0];
        let w = generate(&cfg, &route, 9);
        let mut n = 0;
        for i in 0..w.points().len() {
            if let Some(r) = w.point_protrusion(i) {
                n += 1;
                assert!(r > 0.0 && r <= 1.0, "ratio {r}");
                assert!(w.point_facing(i).is_some(), "a protrusion sits on a facade");
            }
        }
        assert!(n > 50, "{n} protrusions");
        // drawn from their own stream: the rest of the world is as without them
        assert_eq!(w.surfaces(), plain.surfaces());
        assert_eq!(w.points().len(), plain.points().len() + n);
        // a day with other parked cars keeps them aligned with their points
        let day = generate_for_day(&cfg, &route, 9, 10, 0.5);
        let n_day = (0..day.points().len())
            .filter(|&i| day.point_protrusion(i).is_some())
            .count();
        assert_eq!(n_day, n);
    }

    #[test]
    fn v3_paved_forecourts_only_clear_ground_in_front_of_facades() {
        let route = Route::procedural_loop(&RouteConfig::default(), 5, 0, 1).unwrap();
        let mut cfg = WorldConfig::default();
        let off = generate(&cfg, &route, 9);
        cfg.heights.paved_forecourts = true;
        let on = generate(&cfg, &route, 9);
        assert_eq!(on.surfaces(), off.surfaces());
        let (m_on, m_off) = (on.clutter().unwrap(), off.clutter().unwrap());
        let (lo, hi) = route.bounds();
        let (mut cleared, mut kept) = (0, 0);
        let mut x = lo[0];
        while x < hi[0] {
            let mut y = lo[1];
            while y < hi[1] {
                let (a, b) = (m_on.at([x, y]), m_off.at([x, y]));
                // paving only clears
                assert!(a == b || a == 0.0, "{a} vs {b} at ({x}, {y})");
                if a == 0.0 && b > 0.0 {
                    cleared += 1;
                } else if b > 0.0 {
                    kept += 1;
                }
                y += 2.0;
            }
            x += 2.0;
        }
        assert!(cleared > 100, "{cleared} cleared");
        assert!(kept > 10 * cleared, "{kept} kept, {cleared} cleared");
    }
}
