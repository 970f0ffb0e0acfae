//! Routes: where the vehicle is at every microsecond.
//!
//! A [`Route`] is a time-stamped vehicle trajectory in a world frame (metres; yaw positive
//! turns x towards y, as the sensor frame: DESIGN.md section 2) plus the road geometry the
//! world is built along. Poses between samples are interpolated with cubic Hermite splines
//! (C1-smooth position and heading), so every azimuth row gets its own smooth pose.

use radar_io::{Pose2, TimestampUs};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

use crate::config::{Kinematics, RouteConfig};
use crate::error::{Result, SimError};
use crate::rng;

/// One trajectory sample: world pose of the sensor at a time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectorySample {
    /// Seconds since the route start.
    pub t: f64,
    /// World x, metres.
    pub x: f64,
    /// World y, metres.
    pub y: f64,
    /// World yaw, radians, unwrapped (continuous over the whole route).
    pub yaw: f64,
    /// Distance driven along the path so far, metres.
    pub s: f64,
}

/// A polyline parametrised by arc length (metres), with its heading at each point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Polyline {
    /// Points (x, y) in metres.
    pub points: Vec<[f64; 2]>,
    /// Cumulative arc length at each point, metres (first = 0).
    pub s: Vec<f64>,
}

impl Polyline {
    /// Builds a polyline from points, dropping points closer than 1 mm to the previous one.
    pub fn new(points: &[[f64; 2]]) -> Self {
        let mut out = Polyline {
            points: Vec::with_capacity(points.len()),
            s: Vec::with_capacity(points.len()),
        };
        for &p in points {
            match out.points.last() {
                None => {
                    out.points.push(p);
                    out.s.push(0.0);
                }
                Some(&q) => {
                    let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                    if d > 1e-3 {
                        let s = out.s.last().copied().unwrap_or(0.0) + d;
                        out.points.push(p);
                        out.s.push(s);
                    }
                }
            }
        }
        out
    }

    /// Total length, metres.
    pub fn length(&self) -> f64 {
        self.s.last().copied().unwrap_or(0.0)
    }

    /// Position and heading (radians, world frame) at arc length `s` (clamped to the ends).
    pub fn at(&self, s: f64) -> ([f64; 2], f64) {
        let n = self.points.len();
        if n == 0 {
            return ([0.0, 0.0], 0.0);
        }
        if n == 1 {
            return (self.points[0], 0.0);
        }
        let s = s.clamp(0.0, self.length());
        let i = match self.s.binary_search_by(|v| v.total_cmp(&s)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        };
        let (a, b) = (self.points[i], self.points[i + 1]);
        let len = self.s[i + 1] - self.s[i];
        let u = if len > 0.0 {
            (s - self.s[i]) / len
        } else {
            0.0
        };
        let p = [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])];
        (p, (b[1] - a[1]).atan2(b[0] - a[0]))
    }

    /// Points every `step` metres along the polyline (ends included).
    pub fn resample(&self, step: f64) -> Vec<([f64; 2], f64)> {
        let len = self.length();
        let n = (len / step).ceil().max(1.0) as usize;
        (0..=n)
            .map(|i| self.at(len * i as f64 / n as f64))
            .collect()
    }
}

/// How a route was made (stored in `sim.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RouteKind {
    /// A procedural loop on a street grid.
    ProceduralLoop {
        /// Grid node sequence driven, as (column, row) indices.
        nodes: Vec<[i32; 2]>,
    },
    /// Composed from a ground-truth odometry CSV.
    GroundTruth {
        /// The CSV it came from.
        csv: String,
    },
    /// Given directly as trajectory samples.
    Samples,
}

/// A vehicle trajectory with the roads around it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Route {
    /// UNIX time of `t = 0`, microseconds.
    pub start_time_us: TimestampUs,
    /// Trajectory samples in time order (at least two).
    pub samples: Vec<TrajectorySample>,
    /// The driven path (distinct positions, no standstill), for traffic.
    pub path: Polyline,
    /// Whether the path ends where it starts (traffic may then wrap around it).
    pub closed: bool,
    /// Road centre lines to build the world along (the driven path and side streets).
    pub roads: Vec<Polyline>,
    /// Junction positions (x, y), metres: where crossing traffic goes.
    pub junctions: Vec<[f64; 2]>,
    /// How the route was made.
    pub kind: RouteKind,
    /// Where the samples lie on `path` after [`Route::driven`]: the path's arc length at a
    /// sample is `path_offset_m + s`, or `path_offset_m - s` when `path_reversed` (0 and
    /// false for the route as made).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub path_offset_m: f64,
    /// The traversal drives the path backwards (see `path_offset_m`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub path_reversed: bool,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Route {
    /// Builds a route from trajectory samples (times in seconds from `start_time_us`,
    /// strictly increasing). The path is the sample positions; `roads` is that path.
    pub fn from_samples(
        start_time_us: TimestampUs,
        samples: Vec<TrajectorySample>,
        kind: RouteKind,
    ) -> Result<Self> {
        if samples.len() < 2 {
            return Err(SimError::Route(format!(
                "need at least 2 trajectory samples, got {}",
                samples.len()
            )));
        }
        if let Some(i) = (1..samples.len()).find(|&i| samples[i].t <= samples[i - 1].t) {
            return Err(SimError::Route(format!(
                "trajectory sample {i}: time {} s does not increase",
                samples[i].t
            )));
        }
        if let Some(s) = samples
            .iter()
            .find(|s| !(s.t.is_finite() && s.x.is_finite() && s.y.is_finite() && s.yaw.is_finite()))
        {
            return Err(SimError::Route(format!(
                "trajectory sample at t = {} s is not finite",
                s.t
            )));
        }
        let mut samples = samples;
        unwrap_yaw(&mut samples);
        // arc length and path
        let mut pts: Vec<[f64; 2]> = Vec::new();
        let mut s = 0.0;
        for i in 0..samples.len() {
            if i > 0 {
                let (a, b) = (samples[i - 1], samples[i]);
                s += ((b.x - a.x).powi(2) + (b.y - a.y).powi(2)).sqrt();
            }
            samples[i].s = s;
            let p = [samples[i].x, samples[i].y];
            if pts
                .last()
                .is_none_or(|q| (q[0] - p[0]).hypot(q[1] - p[1]) > 0.5)
            {
                pts.push(p);
            }
        }
        let path = Polyline::new(&pts);
        let first = [samples[0].x, samples[0].y];
        let last = samples.last().map(|l| [l.x, l.y]).unwrap_or(first);
        let closed = path.length() > 100.0 && (first[0] - last[0]).hypot(first[1] - last[1]) < 10.0;
        Ok(Route {
            start_time_us,
            samples,
            roads: vec![path.clone()],
            path,
            closed,
            junctions: Vec::new(),
            kind,
            path_offset_m: 0.0,
            path_reversed: false,
        })
    }

    /// A route following a ground-truth odometry CSV (`radar_odometry.csv` columns): the
    /// relative poses are chained (`T_0_k = T_0_1 ... T_{k-1,k}`) and placed at the scans'
    /// mid-times; times are the real traversal's.
    pub fn from_ground_truth_csv(path: &Path) -> Result<Self> {
        let rel = radar_io::gt::read_odometry_csv(path)?;
        if rel.is_empty() {
            return Err(SimError::Route(format!(
                "{}: no relative poses",
                path.display()
            )));
        }
        let t0 = rel[0].destination_timestamp;
        let mut samples = Vec::with_capacity(rel.len() + 1);
        let mut pose = Pose2::identity();
        samples.push(sample_from_pose(0.0, &pose));
        for r in &rel {
            pose *= r.pose;
            let t = (r.source_timestamp - t0) as f64 * 1e-6;
            if t <= samples
                .last()
                .map(|s: &TrajectorySample| s.t)
                .unwrap_or(-1.0)
            {
                continue; // duplicate or out-of-order row: keep the first
            }
            samples.push(sample_from_pose(t, &pose));
        }
        Route::from_samples(
            t0,
            samples,
            RouteKind::GroundTruth {
                csv: path.display().to_string(),
            },
        )
    }

    /// Adds junctions and crossing streets to a route driven along a lone path (a
    /// ground-truth route, whose only road is the path itself), for the world (gaps and
    /// side-street frontage at junctions) and for crossing traffic:
    ///
    /// - at every turn of the path (heading change above 45 deg within 40 m of path) the
    ///   straight continuations of the incoming and the outgoing leg, `length_m` long;
    /// - every `spacing_m` (uniform in the range, deterministic in `seed`) along stretches
    ///   that are straight (heading within 15 deg over 60 m), a side street crossing at 60 to
    ///   120 deg, `length_m` on either side.
    ///
    /// Junctions closer than 30 m to an earlier one are skipped, so a re-driven street gets
    /// its junctions once and the world stays the same on every revisit. Does nothing to a
    /// route that already has junctions (a procedural loop).
    pub fn add_crossing_streets(&mut self, spacing_m: [f64; 2], length_m: f64, seed: u64) {
        if !self.junctions.is_empty() || self.path.length() < 100.0 {
            return;
        }
        let mut rng = rng::stream(seed, rng::tag::ROUTE, 1);
        let len = self.path.length();
        let step = 5.0;
        let heading = |s: f64| self.path.at(s.clamp(0.0, len)).1;
        let turn = |s: f64, half: f64| wrap_angle(heading(s + half) - heading(s - half));
        let mut junctions: Vec<[f64; 2]> = Vec::new();
        let mut roads: Vec<Polyline> = Vec::new();
        let far_from = |js: &[[f64; 2]], p: [f64; 2]| {
            js.iter().all(|q| (q[0] - p[0]).hypot(q[1] - p[1]) >= 30.0)
        };
        let ray = |p: [f64; 2], h: f64, d: f64| [p[0] + d * h.cos(), p[1] + d * h.sin()];
        // turns: the local maxima of the heading change over +-20 m
        let mut s = 20.0;
        while s < len - 20.0 {
            let dh = turn(s, 20.0).abs();
            let is_peak = dh > std::f64::consts::FRAC_PI_4
                && dh >= turn(s - step, 20.0).abs()
                && dh >= turn(s + step, 20.0).abs();
            let (p, _) = self.path.at(s);
            if is_peak && far_from(&junctions, p) {
                let (h_in, h_out) = (heading(s - 20.0), heading(s + 20.0));
                junctions.push(p);
                roads.push(Polyline::new(&[p, ray(p, h_in, length_m)]));
                roads.push(Polyline::new(&[ray(p, h_out, -length_m), p]));
                s += 20.0;
            } else {
                s += step;
            }
        }
        // side streets along straight stretches
        let [lo, hi] = spacing_m;
        let mut s = rng.gen_range(0.0..hi.max(1.0));
        while s < len - 30.0 {
            let (p, h) = self.path.at(s);
            let straight = s > 30.0 && turn(s, 30.0).abs() < 15f64.to_radians();
            let angle: f64 = rng.gen_range(60f64..120.0).to_radians();
            if straight && far_from(&junctions, p) {
                let d = h + angle;
                junctions.push(p);
                roads.push(Polyline::new(&[ray(p, d, -length_m), ray(p, d, length_m)]));
            }
            s += rng.gen_range(lo..=hi.max(lo));
        }
        self.junctions = junctions;
        self.roads.extend(roads);
    }

    /// A procedural closed urban loop on a jittered street grid (about 2 km): junctions,
    /// stops, one stretch re-driven in the same direction and several in the opposite one.
    /// `laps` repeats the loop.
    pub fn procedural_loop(
        config: &RouteConfig,
        seed: u64,
        start_time_us: TimestampUs,
        laps: usize,
    ) -> Result<Self> {
        let mut rng = rng::stream(seed, rng::tag::ROUTE, 0);
        // Street grid: route nodes use columns 0..=3 and rows 0..=2; one extra ring of
        // streets around it gives side roads and far structure.
        let (cols, rows) = (4i32, 3i32);
        let [bmin, bmax] = config.block_size_m;
        let mut xs = vec![0.0f64];
        for _ in 0..(cols + 1) {
            let last = xs.last().copied().unwrap_or(0.0);
            xs.push(last + rng.gen_range(bmin..=bmax));
        }
        let mut ys = vec![0.0f64];
        for _ in 0..(rows + 1) {
            let last = ys.last().copied().unwrap_or(0.0);
            ys.push(last + rng.gen_range(bmin..=bmax));
        }
        let jitter = 0.06 * bmin;
        let nx = xs.len();
        let ny = ys.len();
        let mut node_pos = vec![[0.0f64; 2]; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                node_pos[j * nx + i] = [
                    xs[i] + rng.gen_range(-jitter..=jitter),
                    ys[j] + rng.gen_range(-jitter..=jitter),
                ];
            }
        }
        // grid index (c, r) in -1..=cols, -1..=rows -> position
        let node = |c: i32, r: i32| node_pos[((r + 1) as usize) * nx + (c + 1) as usize];
        let lap: [[i32; 2]; 20] = [
            [0, 0],
            [1, 0],
            [2, 0],
            [3, 0],
            [3, 1],
            [3, 2],
            [2, 2],
            [1, 2],
            [0, 2],
            [0, 1],
            [0, 0],
            [1, 0],
            [1, 1],
            [2, 1],
            [2, 2],
            [3, 2],
            [3, 1],
            [3, 0],
            [2, 0],
            [1, 0],
        ];
        let mut seq: Vec<[i32; 2]> = Vec::new();
        let laps = laps.max(1);
        for l in 0..laps {
            seq.extend_from_slice(&lap);
            if l + 1 < laps && config.kinematics == Kinematics::Car {
                // a lap ends driving from (1, 0) towards (0, 0) and the next starts back
                // towards (1, 0): instead of that U-turn, round the first block
                seq.extend_from_slice(&[[1, 1], [0, 1]]);
            }
        }
        seq.push([0, 0]);
        let corners: Vec<[f64; 2]> = seq.iter().map(|&[c, r]| node(c, r)).collect();
        let turns = filleted_path(&corners, config, &mut rng);
        let path = Polyline::new(&turns.points);
        // speed profile along the path
        let samples = drive(&path, &turns, config, &mut rng);
        let mut roads = Vec::new();
        for r in -1..=rows {
            let pts: Vec<[f64; 2]> = (-1..=cols).map(|c| node(c, r)).collect();
            roads.push(Polyline::new(&pts));
        }
        for c in -1..=cols {
            let pts: Vec<[f64; 2]> = (-1..=rows).map(|r| node(c, r)).collect();
            roads.push(Polyline::new(&pts));
        }
        let mut junctions = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                junctions.push(node(c, r));
            }
        }
        let mut route = Route::from_samples(
            start_time_us,
            samples,
            RouteKind::ProceduralLoop { nodes: seq },
        )?;
        route.path = path;
        route.closed = true;
        route.roads = roads;
        route.junctions = junctions;
        Ok(route)
    }

    /// This route as driven on one traversal: backwards when `reverse` (the last sample
    /// first, heading turned by 180 deg, the stops where they were), then from
    /// `start_offset_m` metres along the driven path (the first trajectory sample at or
    /// beyond it becomes `t = 0`). The roads, junctions and path (what the world and the
    /// traffic are built along) stay those of this route. `(false, 0.0)` gives an exact copy.
    pub fn driven(&self, reverse: bool, start_offset_m: f64) -> Result<Route> {
        let mut out = self.clone();
        if reverse {
            let (t_end, s_end) = (self.duration_s(), self.samples.last().map_or(0.0, |l| l.s));
            out.path_offset_m = self.path_offset_m + s_end;
            out.path_reversed = !self.path_reversed;
            out.samples = self
                .samples
                .iter()
                .rev()
                .map(|q| TrajectorySample {
                    t: t_end - q.t,
                    x: q.x,
                    y: q.y,
                    yaw: q.yaw + std::f64::consts::PI,
                    s: s_end - q.s,
                })
                .collect();
        }
        if start_offset_m > 0.0 {
            let total = out.samples.last().map_or(0.0, |l| l.s);
            let i = out.samples.partition_point(|q| q.s < start_offset_m);
            if start_offset_m >= total || i + 2 > out.samples.len() {
                return Err(SimError::Route(format!(
                    "start offset {start_offset_m:.1} m is beyond the route's {total:.1} m"
                )));
            }
            let (t0, s0) = (out.samples[i].t, out.samples[i].s);
            out.path_offset_m += if out.path_reversed { -s0 } else { s0 };
            out.samples = out.samples[i..]
                .iter()
                .map(|q| TrajectorySample {
                    t: q.t - t0,
                    s: q.s - s0,
                    ..*q
                })
                .collect();
        }
        Ok(out)
    }

    /// Route duration, seconds.
    pub fn duration_s(&self) -> f64 {
        self.samples.last().map(|s| s.t).unwrap_or(0.0)
    }

    /// UNIX time of the last trajectory sample, microseconds.
    pub fn end_time_us(&self) -> TimestampUs {
        self.start_time_us + (self.duration_s() * 1e6).floor() as i64
    }

    /// The sensor's world pose `T_world_sensor` at UNIX time `t_us` (clamped to the route's
    /// time span), interpolated with a cubic Hermite spline.
    pub fn pose_at(&self, t_us: TimestampUs) -> Pose2 {
        let [x, y, yaw] = self.state_at((t_us - self.start_time_us) as f64 * 1e-6);
        Pose2::new(nalgebra::Vector2::new(x, y), yaw)
    }

    /// (x, y, unwrapped yaw) at `t` seconds since the start (clamped).
    pub fn state_at(&self, t: f64) -> [f64; 3] {
        let n = self.samples.len();
        let t = t.clamp(self.samples[0].t, self.samples[n - 1].t);
        let i = match self.samples.binary_search_by(|s| s.t.total_cmp(&t)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        };
        let (a, b) = (&self.samples[i], &self.samples[i + 1]);
        let h = b.t - a.t;
        let u = (t - a.t) / h;
        let tangent = |k: usize, f: fn(&TrajectorySample) -> f64| -> f64 {
            let lo = k.saturating_sub(1);
            let hi = (k + 1).min(n - 1);
            let (sl, sh) = (&self.samples[lo], &self.samples[hi]);
            if sh.t > sl.t {
                (f(sh) - f(sl)) / (sh.t - sl.t)
            } else {
                0.0
            }
        };
        let herm = |f: fn(&TrajectorySample) -> f64| -> f64 {
            let (p0, p1) = (f(a), f(b));
            let (m0, m1) = (tangent(i, f) * h, tangent(i + 1, f) * h);
            let (u2, u3) = (u * u, u * u * u);
            (2.0 * u3 - 3.0 * u2 + 1.0) * p0
                + (u3 - 2.0 * u2 + u) * m0
                + (-2.0 * u3 + 3.0 * u2) * p1
                + (u3 - u2) * m1
        };
        [herm(|s| s.x), herm(|s| s.y), herm(|s| s.yaw)]
    }

    /// Distance driven along the path at `t` seconds since the start (linear in time
    /// between samples), metres.
    pub fn distance_at(&self, t: f64) -> f64 {
        let n = self.samples.len();
        let t = t.clamp(self.samples[0].t, self.samples[n - 1].t);
        let i = match self.samples.binary_search_by(|s| s.t.total_cmp(&t)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        };
        let (a, b) = (&self.samples[i], &self.samples[i + 1]);
        a.s + (b.s - a.s) * (t - a.t) / (b.t - a.t)
    }

    /// The arc length along [`Route::path`] where the vehicle is at time `t` (seconds since
    /// the start): [`Route::distance_at`] mapped through the traversal's start offset and
    /// direction.
    pub fn path_distance_at(&self, t: f64) -> f64 {
        let s = self.distance_at(t);
        if self.path_reversed {
            self.path_offset_m - s
        } else {
            self.path_offset_m + s
        }
    }

    /// The first time (seconds since the start) the vehicle has driven `s` metres.
    pub fn time_at_distance(&self, s: f64) -> f64 {
        let i = self.samples.partition_point(|x| x.s < s);
        if i == 0 {
            return self.samples[0].t;
        }
        if i >= self.samples.len() {
            return self.duration_s();
        }
        let (a, b) = (&self.samples[i - 1], &self.samples[i]);
        if b.s > a.s {
            a.t + (b.t - a.t) * (s - a.s) / (b.s - a.s)
        } else {
            a.t
        }
    }

    /// Axis-aligned bounds of the roads and trajectory, metres: (min, max).
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        let mut add = |p: [f64; 2]| {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        };
        for s in &self.samples {
            add([s.x, s.y]);
        }
        for r in &self.roads {
            for &p in &r.points {
                add(p);
            }
        }
        (lo, hi)
    }
}

fn sample_from_pose(t: f64, pose: &Pose2) -> TrajectorySample {
    TrajectorySample {
        t,
        x: pose.translation.vector.x,
        y: pose.translation.vector.y,
        yaw: pose.rotation.angle(),
        s: 0.0,
    }
}

fn unwrap_yaw(samples: &mut [TrajectorySample]) {
    for i in 1..samples.len() {
        let prev = samples[i - 1].yaw;
        let mut y = samples[i].yaw;
        let two_pi = std::f64::consts::TAU;
        y -= two_pi * ((y - prev) / two_pi).round();
        samples[i].yaw = y;
    }
}

/// Points of a path under construction, with the running arc length.
struct PathBuilder {
    pts: Vec<[f64; 2]>,
    s: f64,
}

impl PathBuilder {
    fn push(&mut self, p: [f64; 2]) {
        if let Some(q) = self.pts.last() {
            self.s += (p[0] - q[0]).hypot(p[1] - q[1]);
        }
        self.pts.push(p);
    }

    /// A straight line from the last point to `b`, in steps of at most 0.5 m.
    fn line_to(&mut self, b: [f64; 2]) {
        let a = *self.pts.last().unwrap_or(&b);
        let d = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = (d / 0.5).ceil().max(1.0) as usize;
        for k in 1..=n {
            let u = k as f64 / n as f64;
            self.push([a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])]);
        }
    }
}

/// A filleted corner path: points every ~0.5 m, the arc length of each interior corner
/// (junction), and the pivots on the spot ([`Kinematics::SkidSteer`] only).
struct TurnPath {
    points: Vec<[f64; 2]>,
    junction_s: Vec<f64>,
    /// (arc length, heading before, signed turn angle), radians.
    pivots: Vec<(f64, f64, f64)>,
}

/// Turns sharper than this (radians, 149 deg) are pivots for a skid-steer platform.
const PIVOT_ANGLE: f64 = 2.6;

/// Replaces each corner of the polyline with a circular arc of radius at least
/// `config.min_turn_radius_m` (a skid-steer platform pivots at near-reversals instead).
fn filleted_path(corners: &[[f64; 2]], config: &RouteConfig, rng: &mut impl Rng) -> TurnPath {
    let mut b = PathBuilder {
        pts: vec![corners[0]],
        s: 0.0,
    };
    let mut junction_s = Vec::new();
    let mut pivots = Vec::new();
    let mut cur = corners[0];
    for k in 1..corners.len() {
        let corner = corners[k];
        if k + 1 == corners.len() {
            b.line_to(corner);
            break;
        }
        let next = corners[k + 1];
        let d1 = [corner[0] - cur[0], corner[1] - cur[1]];
        let d2 = [next[0] - corner[0], next[1] - corner[1]];
        let l1 = d1[0].hypot(d1[1]);
        let l2 = d2[0].hypot(d2[1]);
        let h1 = d1[1].atan2(d1[0]);
        let h2 = d2[1].atan2(d2[0]);
        let mut phi = h2 - h1;
        phi -= std::f64::consts::TAU * (phi / std::f64::consts::TAU).round();
        if phi.abs() < 1e-6 {
            b.line_to(corner);
            junction_s.push(b.s);
            cur = corner;
            continue;
        }
        if config.kinematics == Kinematics::SkidSteer && phi.abs() > PIVOT_ANGLE {
            b.line_to(corner);
            junction_s.push(b.s);
            pivots.push((b.s, h1, phi));
            cur = corner;
            continue;
        }
        let radius = if phi.abs() > 0.35 {
            rng.gen_range(9.0..13.0)
        } else {
            80.0
        };
        let half_tan = (phi.abs() / 2.0).tan();
        // the arc must fit the shorter street (0.45 of it) and keep the minimum radius
        let tdist = (radius * half_tan)
            .min(0.45 * l1)
            .min(0.45 * l2)
            .max(config.min_turn_radius_m * half_tan);
        let radius = tdist / half_tan;
        let p_in = [
            corner[0] - d1[0] / l1 * tdist,
            corner[1] - d1[1] / l1 * tdist,
        ];
        b.line_to(p_in);
        junction_s.push(b.s + tdist);
        // arc from heading h1 to h1 + phi; the centre lies on the side the heading turns to
        let sign = phi.signum();
        let centre = [
            p_in[0] - h1.sin() * sign * radius,
            p_in[1] + h1.cos() * sign * radius,
        ];
        let n = (radius * phi.abs() / 0.5).ceil().max(1.0) as usize;
        for m in 1..=n {
            let a = h1 + phi * m as f64 / n as f64;
            b.push([
                centre[0] + a.sin() * sign * radius,
                centre[1] - a.cos() * sign * radius,
            ]);
        }
        cur = *b.pts.last().unwrap_or(&p_in);
    }
    TurnPath {
        points: b.pts,
        junction_s,
        pivots,
    }
}

/// Drives the path with a speed profile (cruise, turns limited in lateral acceleration and
/// yaw rate, acceleration limits, random stops at junctions, pivots on the spot where the
/// path has them) and returns trajectory samples every 50 ms.
#[allow(clippy::needless_range_loop)] // several arrays indexed in step
fn drive(
    path: &Polyline,
    turns: &TurnPath,
    config: &RouteConfig,
    rng: &mut impl Rng,
) -> Vec<TrajectorySample> {
    let junction_s = &turns.junction_s;
    let n = path.points.len();
    // curvature-limited speed at each point
    let mut vmax = vec![config.cruise_speed_mps; n];
    for i in 1..n.saturating_sub(1) {
        let (_, h0) = path.at(path.s[i - 1]);
        let (_, h1) = path.at(path.s[i]);
        let mut dh = h1 - h0;
        dh -= std::f64::consts::TAU * (dh / std::f64::consts::TAU).round();
        let ds = path.s[i] - path.s[i - 1];
        let kappa = if ds > 0.0 { dh.abs() / ds } else { 0.0 };
        if kappa > 1e-6 {
            vmax[i] = vmax[i]
                .min((config.lateral_accel_mps2 / kappa).sqrt())
                .min(config.max_yaw_rate_radps / kappa);
        }
    }
    // smooth the limit a little (heading differences are noisy on sampled arcs)
    let raw = vmax.clone();
    for i in 0..n {
        let lo = i.saturating_sub(3);
        let hi = (i + 3).min(n - 1);
        vmax[i] = raw[lo..=hi].iter().copied().fold(f64::INFINITY, f64::min);
    }
    // stops at junctions
    let mut dwell = vec![0.0f64; n];
    for &sj in junction_s {
        if rng.gen::<f64>() < config.stop_probability {
            let [a, b] = config.stop_duration_s;
            let i = path.s.partition_point(|&s| s < sj - 6.0).min(n - 1);
            vmax[i] = 0.0;
            dwell[i] = rng.gen_range(a..=b);
        }
    }
    // pivots: stop at the corner and turn on the spot (smoothstep in time, peak yaw rate
    // pivot_yaw_rate_radps): index -> (heading before, angle, duration)
    let mut pivot_at: HashMap<usize, (f64, f64, f64)> = HashMap::new();
    for &(sp, h_in, phi) in &turns.pivots {
        let i = path.s.partition_point(|&s| s < sp - 1e-6).min(n - 1);
        let duration = 1.5 * phi.abs() / config.pivot_yaw_rate_radps;
        vmax[i] = 0.0;
        dwell[i] += duration;
        pivot_at.insert(i, (h_in, phi, duration));
    }
    vmax[0] = 0.0;
    vmax[n - 1] = 0.0;
    // forward / backward acceleration passes
    let a = config.accel_mps2;
    let mut v = vmax.clone();
    for i in 1..n {
        let ds = path.s[i] - path.s[i - 1];
        v[i] = v[i].min((v[i - 1] * v[i - 1] + 2.0 * a * ds).sqrt());
    }
    for i in (0..n - 1).rev() {
        let ds = path.s[i + 1] - path.s[i];
        v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * a * ds).sqrt());
    }
    // time at each point (dwell added after arriving)
    let mut t_arr = vec![0.0f64; n];
    let mut t_dep = vec![0.0f64; n];
    t_dep[0] = dwell[0] + 1.0; // a second standing still at the start
    for i in 1..n {
        let ds = path.s[i] - path.s[i - 1];
        let vm = 0.5 * (v[i] + v[i - 1]);
        let dt = if vm > 1e-6 { ds / vm } else { 0.0 };
        let dt = if vm > 1e-6 { dt } else { (2.0 * ds / a).sqrt() };
        t_arr[i] = t_dep[i - 1] + dt;
        t_dep[i] = t_arr[i] + dwell[i];
    }
    // samples every 50 ms: position from s(t) (linear in s between points)
    let total = t_arr[n - 1] + 1.0;
    let step = 0.05;
    let count = (total / step).ceil() as usize + 1;
    let mut out = Vec::with_capacity(count);
    let mut i = 0usize;
    for k in 0..count {
        let t = k as f64 * step;
        while i + 1 < n && t_arr[i + 1] <= t {
            i += 1;
        }
        let s = if i + 1 >= n || t <= t_dep[i] {
            path.s[i]
        } else {
            let u = (t - t_dep[i]) / (t_arr[i + 1] - t_dep[i]).max(1e-9);
            path.s[i] + u.clamp(0.0, 1.0) * (path.s[i + 1] - path.s[i])
        };
        let (p, mut h) = path.at(s);
        if let Some(&(h_in, phi, duration)) = pivot_at.get(&i) {
            if t >= t_arr[i] && t <= t_dep[i] {
                let u = ((t - t_arr[i]) / duration).clamp(0.0, 1.0);
                h = h_in + phi * u * u * (3.0 - 2.0 * u);
            }
        }
        out.push(TrajectorySample {
            t,
            x: p[0],
            y: p[1],
            yaw: h,
            s,
        });
    }
    // heading during standstill: keep the last moving heading (at() of a corner is the
    // next segment's heading, fine); smooth the heading over +-0.25 s to avoid kinks
    let raw: Vec<f64> = {
        let mut tmp = out.clone();
        unwrap_yaw(&mut tmp);
        tmp.iter().map(|s| s.yaw).collect()
    };
    for k in 0..out.len() {
        let lo = k.saturating_sub(5);
        let hi = (k + 5).min(out.len() - 1);
        out[k].yaw = raw[lo..=hi].iter().sum::<f64>() / (hi - lo + 1) as f64;
    }
    out
}

/// `a` wrapped to (-pi, pi].
fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let w = a - tau * (a / tau).round();
    if w <= -std::f64::consts::PI {
        w + tau
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loop_is_closed_and_smooth() {
        let r = Route::procedural_loop(&RouteConfig::default(), 3, 0, 1).unwrap();
        assert!(r.closed);
        let len = r.path.length();
        assert!(len > 1500.0 && len < 3500.0, "length {len}");
        let d = r.duration_s();
        assert!(d > 150.0 && d < 800.0, "duration {d}");
        // speeds stay plausible and headings continuous at 10 ms steps
        let mut prev = r.state_at(0.0);
        let mut t = 0.01;
        while t < d {
            let s = r.state_at(t);
            let v = (s[0] - prev[0]).hypot(s[1] - prev[1]) / 0.01;
            assert!(v < 15.0, "speed {v} at {t}");
            assert!((s[2] - prev[2]).abs() < 0.02, "yaw jump at {t}");
            prev = s;
            t += 0.01;
        }
    }

    /// An L-shaped drive: 300 m east, a right turn, 300 m south (x forward = east, y right
    /// = south), sampled every 0.5 s at 10 m/s.
    fn l_route() -> Route {
        let mut samples = Vec::new();
        let (mut t, mut x, mut y, mut yaw) = (0.0, 0.0, 0.0, 0.0f64);
        let turn_start = 300.0;
        let radius = 10.0;
        let mut s = 0.0;
        while s < 600.0 + radius * std::f64::consts::FRAC_PI_2 {
            samples.push(TrajectorySample {
                t,
                x,
                y,
                yaw,
                s: 0.0,
            });
            let ds = 5.0;
            let in_turn = s >= turn_start && s < turn_start + radius * std::f64::consts::FRAC_PI_2;
            if in_turn {
                yaw += ds / radius;
            }
            x += ds * yaw.cos();
            y += ds * yaw.sin();
            s += ds;
            t += 0.5;
        }
        Route::from_samples(0, samples, RouteKind::Samples).unwrap()
    }

    #[test]
    fn crossing_streets_at_turns_and_along_straights() {
        let mut r = l_route();
        assert_eq!(r.roads.len(), 1);
        r.add_crossing_streets([100.0, 150.0], 120.0, 7);
        // the turn near (300, 0) .. (310, 10) is a junction with both legs continued
        let turn = r
            .junctions
            .iter()
            .find(|j| (j[0] - 307.0).hypot(j[1] - 3.0) < 15.0)
            .copied();
        assert!(turn.is_some(), "junctions {:?}", r.junctions);
        // side streets along both straights, spaced as asked, none doubled
        assert!(r.junctions.len() >= 4, "{} junctions", r.junctions.len());
        for (i, a) in r.junctions.iter().enumerate() {
            for b in &r.junctions[i + 1..] {
                assert!((a[0] - b[0]).hypot(a[1] - b[1]) >= 30.0);
            }
        }
        assert!(r.roads.len() > r.junctions.len());
        // every crossing street passes through its junction and leaves the path
        for road in &r.roads[1..] {
            let far = road
                .points
                .iter()
                .map(|p| {
                    r.path
                        .resample(2.0)
                        .iter()
                        .map(|(q, _)| (q[0] - p[0]).hypot(q[1] - p[1]))
                        .fold(f64::INFINITY, f64::min)
                })
                .fold(0.0, f64::max);
            assert!(far > 60.0, "a crossing street stays on the path");
        }
        // deterministic, and a second call changes nothing
        let mut again = l_route();
        again.add_crossing_streets([100.0, 150.0], 120.0, 7);
        assert_eq!(again.junctions, r.junctions);
        let n = r.roads.len();
        r.add_crossing_streets([100.0, 150.0], 120.0, 7);
        assert_eq!(r.roads.len(), n);
    }

    #[test]
    fn hermite_passes_through_samples() {
        let samples: Vec<TrajectorySample> = (0..5)
            .map(|i| TrajectorySample {
                t: i as f64,
                x: (i * i) as f64,
                y: 0.5 * i as f64,
                yaw: 0.1 * i as f64,
                s: 0.0,
            })
            .collect();
        let r = Route::from_samples(10, samples, RouteKind::Samples).unwrap();
        let s = r.state_at(2.0);
        assert!((s[0] - 4.0).abs() < 1e-12 && (s[1] - 1.0).abs() < 1e-12);
        assert!((s[2] - 0.2).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_samples() {
        assert!(Route::from_samples(0, vec![], RouteKind::Samples).is_err());
        let s = TrajectorySample {
            t: 0.0,
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
            s: 0.0,
        };
        assert!(Route::from_samples(0, vec![s, s], RouteKind::Samples).is_err());
    }
}
