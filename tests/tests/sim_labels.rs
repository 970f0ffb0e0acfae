//! Per-bin static/moving labels of simulated scans (`write_labels`, `--labels`): a vehicle
//! driving past a wall is labelled moving (2) where it is, with its sidelobes and volume
//! tail, the wall is static (1) and empty range is noise (0).

use radar_sim::{
    ArtefactConfig, Material, Route, RouteKind, SensorConfig, Shape, SimConfig, Simulator, Surface,
    Traffic, TrafficConfig, TrajectorySample, Vehicle, VehicleKind, World,
};

const START_US: i64 = 1_600_000_000_000_000;

/// The ego drives east at 5 m/s along y = 0; a wall runs along y = 20 m (to the right);
/// a bus drives west along y = -12 m (to the left) and passes the ego at about 2 s.
fn scene(artefacts: ArtefactConfig) -> Simulator {
    let samples = (0..=80)
        .map(|k| {
            let t = 0.05 * k as f64;
            TrajectorySample {
                t,
                x: 5.0 * t,
                y: 0.0,
                yaw: 0.0,
                s: 0.0,
            }
        })
        .collect();
    let route = Route::from_samples(START_US, samples, RouteKind::Samples).unwrap();
    let world = World::from_parts(
        vec![Surface {
            shape: Shape::Segment {
                a: [-100.0, 20.0],
                b: [100.0, 20.0],
            },
            material: Material::Concrete,
        }],
        vec![],
        4.0,
    );
    // the path's arc length runs east; the bus drives against it, 12 m to its left
    let traffic = Traffic {
        vehicles: vec![Vehicle {
            kind: VehicleKind::Bus,
            road: None,
            s0: 30.0,
            velocity: -10.0,
            lateral: -12.0,
        }],
    };
    let config = SimConfig {
        duration_s: Some(4.0),
        sensor: SensorConfig {
            bins: 1500,
            ..SensorConfig::default()
        },
        artefacts,
        traffic: TrafficConfig {
            vehicles_in_range: 0.0,
            ..TrafficConfig::default()
        },
        write_labels: true,
        ..SimConfig::default()
    };
    Simulator::from_parts(config, route, world, traffic).unwrap()
}

#[test]
fn a_passing_bus_is_labelled_moving_and_the_wall_static() {
    let sim = scene(ArtefactConfig::clean());
    let s = sim.scan(6); // about 1.6 s: the bus is ahead-left, about 15 m away
    let labels = s.labels.as_ref().expect("labels requested");
    let (rows, bins) = (s.scan.rows(), s.scan.bins);
    assert_eq!(labels.len(), rows * bins);
    let res = s.scan.range_resolution;
    let count = |row_range: std::ops::Range<usize>, lo_m: f64, hi_m: f64, label: u8| {
        let (k0, k1) = ((lo_m / res) as usize, ((hi_m / res) as usize).min(bins));
        row_range
            .flat_map(|r| (k0..k1).map(move |k| (r, k)))
            .filter(|&(r, k)| labels[r * bins + k] == label)
            .count()
    };
    // azimuth 90 deg (row 100) looks right at the wall 20 m away
    assert!(count(95..105, 19.0, 21.5, 1) > 50, "wall not static");
    assert_eq!(count(95..105, 19.0, 21.5, 2), 0, "wall labelled moving");
    // the bus is to the left (azimuths 270-360 deg, rows 300-400) within 30 m
    let moving = count(300..400, 4.5, 30.0, 2);
    assert!(moving > 100, "only {moving} moving bins on the bus");
    assert_eq!(count(0..rows, 4.5, 60.0, 2), count(250..400, 4.5, 60.0, 2));
    // far to the left, beyond the bus and its sidelobes: nothing but noise
    assert_eq!(
        count(210..390, 50.0, 64.0, 1) + count(210..390, 50.0, 64.0, 2),
        0
    );
    // deterministic
    assert_eq!(sim.scan(6).labels, s.labels);
}

/// With the sensor artefacts on, the bus's range and azimuth sidelobes move with it and are
/// labelled moving too (masks trained on the labels learn to drop them).
#[test]
fn sidelobes_of_a_moving_vehicle_are_labelled_moving() {
    let moving = |artefacts| {
        let s = scene(artefacts).scan(6);
        s.labels.unwrap().iter().filter(|&&l| l == 2).count()
    };
    let (clean, full) = (
        moving(ArtefactConfig::clean()),
        moving(ArtefactConfig::default()),
    );
    assert!(
        full > clean + clean / 10,
        "moving bins: clean {clean}, with artefacts {full}"
    );
}
