//! Moving vehicles: cars and buses driving along the route (both directions) and along the
//! other roads (crossing the route at junctions). They occlude what is behind them and are
//! the distractors that odometry must ignore.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::config::TrafficConfig;
use crate::rng;
use crate::route::{Polyline, Route};

/// Vehicle types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VehicleKind {
    /// 4.5 x 1.8 m.
    Car,
    /// 6 x 2.2 m.
    Van,
    /// 12 x 2.5 m: occludes much of the view.
    Bus,
}

impl VehicleKind {
    /// (length, width), metres.
    /// One-way power transmission past the vehicle (the roof-mounted beam passes partly
    /// over cars; vans and buses are opaque).
    pub fn transmission(self) -> f64 {
        match self {
            VehicleKind::Car => 0.5,
            VehicleKind::Van | VehicleKind::Bus => 0.0,
        }
    }

    /// (length, width), metres.
    pub fn size(self) -> (f64, f64) {
        match self {
            VehicleKind::Car => (4.5, 1.8),
            VehicleKind::Van => (6.0, 2.2),
            VehicleKind::Bus => (12.0, 2.5),
        }
    }
}

/// A vehicle driving at constant speed along a line (the route path or another road).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vehicle {
    /// Type (and so size).
    pub kind: VehicleKind,
    /// Which line: `None` = the route path, `Some(i)` = `route.roads[i]`.
    pub road: Option<usize>,
    /// Arc length along the line at route time 0, metres.
    pub s0: f64,
    /// Signed speed along the line, m/s (negative drives against the line's direction).
    pub velocity: f64,
    /// Lateral offset from the line (positive to the right of the line's direction), metres.
    pub lateral: f64,
}

/// All moving vehicles of a simulation.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Traffic {
    /// The vehicles.
    pub vehicles: Vec<Vehicle>,
}

/// Centre-to-centre distance below which a vehicle would hit the ego vehicle, metres.
const EGO_CLEARANCE_M: f64 = 3.2;
/// Range within which a vehicle counts as "in sensor range", metres.
const IN_RANGE_M: f64 = 150.0;

impl Vehicle {
    /// Centre position and heading at route time `t` (seconds), or `None` when the vehicle
    /// is off its line (open lines) at that time.
    pub fn state_at(&self, route: &Route, t: f64) -> Option<([f64; 2], f64)> {
        let line: &Polyline = match self.road {
            None => &route.path,
            Some(i) => route.roads.get(i)?,
        };
        let len = line.length();
        if len <= 0.0 {
            return None;
        }
        let mut s = self.s0 + self.velocity * t;
        let wraps = self.road.is_none() && route.closed;
        if wraps {
            s = s.rem_euclid(len);
        } else if !(0.0..=len).contains(&s) {
            return None;
        }
        let (p, h) = line.at(s);
        let n = [-h.sin(), h.cos()];
        let c = [p[0] + self.lateral * n[0], p[1] + self.lateral * n[1]];
        let heading = if self.velocity >= 0.0 {
            h
        } else {
            h + std::f64::consts::PI
        };
        Some((c, heading))
    }

    /// The four sides of the vehicle's box at route time `t`, as segments.
    pub fn outline_at(&self, route: &Route, t: f64) -> Option<[[f64; 2]; 4]> {
        let (c, h) = self.state_at(route, t)?;
        let (len, wid) = self.kind.size();
        let (u, v) = ([h.cos(), h.sin()], [-h.sin(), h.cos()]);
        let (a, b) = (0.5 * len, 0.5 * wid);
        Some([
            [c[0] + a * u[0] - b * v[0], c[1] + a * u[1] - b * v[1]],
            [c[0] + a * u[0] + b * v[0], c[1] + a * u[1] + b * v[1]],
            [c[0] - a * u[0] + b * v[0], c[1] - a * u[1] + b * v[1]],
            [c[0] - a * u[0] - b * v[0], c[1] - a * u[1] - b * v[1]],
        ])
    }
}

impl Traffic {
    /// Generates traffic for `duration_s` seconds of `route` (deterministic in `seed`):
    /// vehicles are added until on average `config.vehicles_in_range` are within 150 m of
    /// the ego vehicle; none ever comes closer than a passing distance.
    pub fn generate(config: &TrafficConfig, route: &Route, duration_s: f64, seed: u64) -> Self {
        let mut rng = rng::stream(seed, rng::tag::TRAFFIC, 0);
        let mut vehicles = Vec::new();
        if config.vehicles_in_range <= 0.0 || route.path.length() < 50.0 {
            return Traffic { vehicles };
        }
        let step = 1.0;
        let times: Vec<f64> = (0..=((duration_s / step).ceil() as usize))
            .map(|k| (k as f64 * step).min(duration_s))
            .collect();
        let ego: Vec<[f64; 2]> = times
            .iter()
            .map(|&t| {
                let s = route.state_at(t);
                [s[0], s[1]]
            })
            .collect();
        // crossing candidates: other roads (procedural grids); none for a lone path
        let crossing_roads: Vec<usize> = (0..route.roads.len())
            .filter(|&i| route.roads[i] != route.path)
            .collect();
        let mut in_range = 0.0;
        let mut attempts = 0;
        while in_range < config.vehicles_in_range && attempts < 5000 {
            attempts += 1;
            let kind = if rng.gen::<f64>() < config.bus_fraction {
                VehicleKind::Bus
            } else if rng.gen::<f64>() < 0.2 {
                VehicleKind::Van
            } else {
                VehicleKind::Car
            };
            let [vmin, vmax] = config.speed_mps;
            let speed = rng.gen_range(vmin..=vmax);
            let t_meet = rng.gen_range(0.0..duration_s.max(1e-3));
            let crossing =
                !crossing_roads.is_empty() && rng.gen::<f64>() < config.crossing_fraction;
            let v = if crossing {
                // a road passing near the ego at t_meet, driven through that point at a
                // time a few seconds away from the ego's
                let e = route.state_at(t_meet);
                let ri = crossing_roads[rng.gen_range(0..crossing_roads.len())];
                let line = &route.roads[ri];
                let (s_near, d) = nearest_on(line, [e[0], e[1]]);
                if d > 40.0 {
                    continue;
                }
                let dir = if rng.gen::<bool>() { 1.0 } else { -1.0 };
                let dt = rng.gen_range(3.0..12.0) * if rng.gen::<bool>() { 1.0 } else { -1.0 };
                Vehicle {
                    kind,
                    road: Some(ri),
                    s0: s_near - dir * speed * (t_meet + dt),
                    velocity: dir * speed,
                    lateral: 1.75 * dir,
                }
            } else {
                let oncoming = rng.gen::<bool>();
                // where the ego is along the path (a traversal may start part-way along
                // it or drive it backwards)
                let s_ego = route
                    .path_distance_at(t_meet)
                    .rem_euclid(route.path.length().max(1e-9));
                let dir = if oncoming { -1.0 } else { 1.0 };
                let lateral = if oncoming { -3.5 } else { 3.5 };
                Vehicle {
                    kind,
                    road: None,
                    s0: s_ego - dir * speed * t_meet,
                    velocity: dir * speed,
                    lateral: -lateral, // oncoming passes on the ego's right (+y)
                }
            };
            // reject vehicles that would hit the ego vehicle
            let mut count = 0usize;
            let mut collides = false;
            for (k, &t) in times.iter().enumerate() {
                if let Some((c, _)) = v.state_at(route, t) {
                    let d = (c[0] - ego[k][0]).hypot(c[1] - ego[k][1]);
                    if d < IN_RANGE_M {
                        count += 1;
                    }
                    if d < 30.0 && close_approach(&v, route, t - step, t + step) {
                        collides = true;
                        break;
                    }
                }
            }
            if collides || count == 0 {
                continue;
            }
            in_range += count as f64 / times.len() as f64;
            vehicles.push(v);
        }
        Traffic { vehicles }
    }

    /// Indices of vehicles within `radius` metres of `centre` at route time `t`.
    pub fn near(&self, route: &Route, t: f64, centre: [f64; 2], radius: f64) -> Vec<usize> {
        (0..self.vehicles.len())
            .filter(|&i| {
                self.vehicles[i]
                    .state_at(route, t)
                    .is_some_and(|(c, _)| (c[0] - centre[0]).hypot(c[1] - centre[1]) < radius)
            })
            .collect()
    }
}

/// Whether the vehicle comes within [`EGO_CLEARANCE_M`] of the ego between `t0` and `t1`.
fn close_approach(v: &Vehicle, route: &Route, t0: f64, t1: f64) -> bool {
    let n = 40;
    (0..=n).any(|k| {
        let t = t0 + (t1 - t0) * k as f64 / n as f64;
        let e = route.state_at(t);
        v.state_at(route, t)
            .is_some_and(|(c, _)| (c[0] - e[0]).hypot(c[1] - e[1]) < EGO_CLEARANCE_M)
    })
}

/// Arc length of the point of `line` nearest to `p`, and its distance.
fn nearest_on(line: &Polyline, p: [f64; 2]) -> (f64, f64) {
    let mut best = (0.0, f64::INFINITY);
    for w in 0..line.points.len().saturating_sub(1) {
        let (a, b) = (line.points[w], line.points[w + 1]);
        let e = [b[0] - a[0], b[1] - a[1]];
        let l2 = e[0] * e[0] + e[1] * e[1];
        let u = if l2 > 0.0 {
            (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = [a[0] + u * e[0], a[1] + u * e[1]];
        let d = (q[0] - p[0]).hypot(q[1] - p[1]);
        if d < best.1 {
            best = (line.s[w] + u * (line.s[w + 1] - line.s[w]), d);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RouteConfig;
    use crate::route::{RouteKind, TrajectorySample};

    /// A straight path east of `length_m` metres at 8 m/s, as a gt CSV route would be.
    fn straight_east(length_m: f64) -> Route {
        let samples: Vec<TrajectorySample> = (0..=(length_m / 4.0) as usize)
            .map(|i| TrajectorySample {
                t: 0.5 * i as f64,
                x: 4.0 * i as f64,
                y: 0.0,
                yaw: 0.0,
                s: 0.0,
            })
            .collect();
        Route::from_samples(0, samples, RouteKind::Samples).unwrap()
    }

    #[test]
    fn traffic_crosses_at_the_junctions_of_a_ground_truth_route() {
        // a lone straight path, as read from a gt CSV: 1 km east at 8 m/s
        let mut route = straight_east(1000.0);
        let none = Traffic::generate(&TrafficConfig::default(), &route, 120.0, 3);
        assert!(none.vehicles.iter().all(|v| v.road.is_none()));
        route.add_crossing_streets([120.0, 200.0], 150.0, 3);
        assert!(route.junctions.len() >= 4);
        let cfg = TrafficConfig {
            vehicles_in_range: 6.0,
            crossing_fraction: 0.5,
            ..TrafficConfig::default()
        };
        let tr = Traffic::generate(&cfg, &route, 120.0, 3);
        // crossing vehicles drive side streets through the path (from one side to the other)
        let crossing: Vec<&Vehicle> = tr.vehicles.iter().filter(|v| v.road.is_some()).collect();
        assert!(crossing.len() >= 2, "{} crossing vehicles", crossing.len());
        let crosses = |v: &Vehicle| {
            let ys: Vec<f64> = (0..240)
                .filter_map(|k| v.state_at(&route, 0.5 * k as f64).map(|(c, _)| c[1]))
                .collect();
            ys.iter().any(|&y| y < -5.0) && ys.iter().any(|&y| y > 5.0)
        };
        assert!(crossing.iter().any(|v| crosses(v)));
    }

    #[test]
    fn traffic_meets_a_traversal_that_starts_part_way_or_drives_backwards() {
        // an open path, as read from a gt CSV (a loop would bring any vehicle round): 2 km
        // east at 8 m/s, driven for 60 s (480 m) from the start, from 1 km in, and backwards
        let route = straight_east(2000.0);
        let cfg = TrafficConfig {
            vehicles_in_range: 5.0,
            ..TrafficConfig::default()
        };
        let d = 60.0;
        for (reverse, offset) in [(false, 0.0), (false, 1000.0), (true, 300.0)] {
            let driven = route.driven(reverse, offset).unwrap();
            // the path position of the ego is where the path is
            for t in [0.0, 20.0, 40.0] {
                let e = driven.state_at(t);
                let (p, _) = driven
                    .path
                    .at(driven.path_distance_at(t).rem_euclid(driven.path.length()));
                assert!(
                    (p[0] - e[0]).hypot(p[1] - e[1]) < 1.0,
                    "reverse {reverse}, offset {offset}: path {p:?} vs ego {e:?} at {t} s"
                );
            }
            let tr = Traffic::generate(&cfg, &driven, d, 4);
            let mut seen = 0usize;
            for k in 0..120 {
                let t = 0.5 * k as f64;
                let e = driven.state_at(t);
                seen += tr
                    .vehicles
                    .iter()
                    .filter_map(|v| v.state_at(&driven, t))
                    .filter(|(c, _)| (c[0] - e[0]).hypot(c[1] - e[1]) < IN_RANGE_M)
                    .count();
            }
            let mean = seen as f64 / 120.0;
            assert!(
                mean > 0.5 * cfg.vehicles_in_range,
                "reverse {reverse}, offset {offset}: {mean:.1} vehicles in range on average"
            );
        }
    }

    #[test]
    fn traffic_fills_the_view_and_never_hits_the_ego() {
        let route = Route::procedural_loop(&RouteConfig::default(), 2, 0, 1).unwrap();
        let cfg = TrafficConfig {
            vehicles_in_range: 5.0,
            ..TrafficConfig::default()
        };
        let d = 120.0;
        let tr = Traffic::generate(&cfg, &route, d, 4);
        assert!(tr.vehicles.len() >= 5, "{} vehicles", tr.vehicles.len());
        assert!(tr
            .vehicles
            .iter()
            .any(|v| v.velocity < 0.0 && v.road.is_none()));
        let mut t = 0.0;
        let mut seen = 0usize;
        while t < d {
            let e = route.state_at(t);
            for v in &tr.vehicles {
                if let Some((c, _)) = v.state_at(&route, t) {
                    let dist = (c[0] - e[0]).hypot(c[1] - e[1]);
                    assert!(
                        dist >= EGO_CLEARANCE_M - 0.3,
                        "vehicle {dist} m from ego at {t}"
                    );
                    if dist < IN_RANGE_M {
                        seen += 1;
                    }
                }
            }
            t += 0.5;
        }
        let mean = seen as f64 / (d / 0.5);
        assert!(mean > 2.5, "mean in range {mean}");
    }
}
