//! Maps from the command line (issue 16) on two short simulated drives of one world: `run
//! --save-map` writes a map, `run --map --update-map` localises the second day against it
//! (poses_map.csv) and merges it (the part already mapped is thinned, the new part added),
//! `map info --json` and `map export` read it back, and a damaged map gives an error naming
//! the file.

use std::path::Path;
use std::process::Command;

fn radar_slam(args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_radar-slam"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "radar-slam {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn simulate(dir: &Path, seed: &str, seconds: &str, offset: &str) {
    radar_slam(&[
        "simulate",
        "-o",
        dir.to_str().unwrap(),
        "--world-seed",
        "31",
        "--seed",
        seed,
        "--duration",
        seconds,
        "--start-offset",
        offset,
        "--traffic",
        "4",
    ]);
}

#[test]
fn save_localise_merge_info_and_export_a_map() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("day1"), tmp.path().join("day2"));
    simulate(&a, "1", "12", "0");
    // the second day starts inside the mapped stretch and drives on past its end
    simulate(&b, "2", "14", "50");
    let map = tmp.path().join("street.map");
    let m = map.to_str().unwrap();
    radar_slam(&[
        "run",
        a.to_str().unwrap(),
        "-o",
        tmp.path().join("out1").to_str().unwrap(),
        "-q",
        "--save-map",
        m,
    ]);
    let info = |path: &str| -> serde_json::Value {
        serde_json::from_slice(&radar_slam(&["map", "info", path, "--json"]).stdout).unwrap()
    };
    let first = info(m);
    let k1 = first["keyframes"].as_u64().unwrap();
    assert!(k1 > 10, "{first}");
    assert_eq!(first["sessions"].as_array().unwrap().len(), 1);
    let out2 = tmp.path().join("out2");
    // a vehicle listening to the map-frame poses while the second day runs (--publish)
    let service = format!("radar-slam-test-map-publish-{}", std::process::id());
    let listener = Command::new(env!("CARGO_BIN_EXE_radar-slam"))
        .args(["listen", &service, "--json", "--timeout", "60"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let run2 = radar_slam(&[
        "run",
        b.to_str().unwrap(),
        "-o",
        out2.to_str().unwrap(),
        "-q",
        "--map",
        m,
        "--update-map",
        "--publish",
        &service,
    ]);
    let received = listener.wait_with_output().unwrap();
    let rows: Vec<serde_json::Value> = String::from_utf8(received.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let localised: Vec<&serde_json::Value> =
        rows.iter().filter(|r| r["kind"] == "localised").collect();
    let text = String::from_utf8_lossy(&run2.stdout).to_string();
    assert!(text.contains("first fix at scan"), "{text}");
    let loc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("localisation.json")).unwrap())
            .unwrap();
    let metrics = &loc["metrics_vs_world_gt"];
    assert_eq!(metrics["false_fixes"], 0, "{loc}");
    assert!(metrics["first_fix_frame"].as_u64().unwrap() <= 5, "{loc}");
    let rows = std::fs::read_to_string(out2.join("poses_map.csv")).unwrap();
    assert!(rows.starts_with("radar_timestamp,x,y,yaw,cov_xx"));
    assert!(rows.lines().count() > 40, "{} rows", rows.lines().count());
    // every scan with a map pose was published in the prior map's frame, with its flag; the
    // last one is the last row of poses_map.csv
    let with_pose = rows.lines().skip(1).count();
    assert!(
        localised.len() + 6 >= with_pose && localised.len() <= with_pose,
        "{} localised poses published, {with_pose} map poses",
        localised.len()
    );
    assert!(localised.iter().all(|r| r["frame_id"] == "prior_map"));
    let anchored = localised.iter().filter(|r| r["localised"] == true).count();
    assert!(
        anchored * 10 >= localised.len() * 9,
        "{anchored} of {}",
        localised.len()
    );
    let last: Vec<f64> = rows
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let published = localised.last().unwrap();
    assert_eq!(
        published["radar_timestamp"].as_i64().unwrap(),
        last[0] as i64
    );
    assert!((published["x"].as_f64().unwrap() - last[1]).abs() < 1e-6);
    let merged = info(m);
    let sessions = merged["sessions"].as_array().unwrap();
    assert_eq!(sessions.len(), 2, "{merged}");
    let added = sessions[1]["keyframes"].as_u64().unwrap();
    let scans2 = sessions[1]["scans"].as_u64().unwrap();
    // the overlap is thinned: far fewer keyframes than the second day had scans
    assert!(
        added >= 1 && added < scans2 / 2,
        "{added} keyframes added from {scans2} scans: {merged}"
    );
    assert_eq!(merged["keyframes"].as_u64().unwrap(), k1 + added);
    let export = tmp.path().join("export");
    radar_slam(&["map", "export", m, "-o", export.to_str().unwrap()]);
    let csv = std::fs::read_to_string(export.join("keyframes.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, k1 + added + 1);
    let png = image::open(export.join("map.png")).unwrap().to_rgb8();
    assert!(png.width() > 100 && png.height() > 100);
    // both sessions' trajectories are drawn in their colours
    let has = |c: [u8; 3]| png.pixels().any(|p| p.0 == c);
    assert!(has([255, 80, 60]));
    assert!(added < 2 || has([60, 170, 255]));
    // a damaged map is an error naming the file
    std::fs::write(&map, b"not a map").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_radar-slam"))
        .args(["map", "info", m])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("street.map"), "{err}");
}

/// `keyframes.csv` of an exported map: `(radar_timestamp, x, y, yaw)` per keyframe.
fn exported_keyframes(map: &Path, dir: &Path) -> Vec<(i64, f64, f64, f64)> {
    radar_slam(&[
        "map",
        "export",
        map.to_str().unwrap(),
        "-o",
        dir.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(dir.join("keyframes.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let n = |i: usize| f[i].parse::<f64>().unwrap();
            (f[2].parse().unwrap(), n(3), n(4), n(5))
        })
        .collect()
}

#[test]
fn a_surveyed_map_takes_its_keyframe_poses_from_the_reference_trajectory() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("day1");
    simulate(&a, "3", "20", "0");
    // the world poses relative to the first scan: what a surveyed map must hold
    let world = std::fs::read_to_string(a.join("gt").join("world_poses.csv")).unwrap();
    let world: std::collections::HashMap<i64, (f64, f64, f64)> = world
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            (f[0] as i64, (f[1], f[2], f[3]))
        })
        .collect();
    let first = *world.keys().min().unwrap();
    let relative = |t: i64| {
        let (x0, y0, a0) = world[&first];
        let (x, y, a) = world[&t];
        let (c, s) = (a0.cos(), a0.sin());
        let (dx, dy) = (x - x0, y - y0);
        let yaw = (a - a0 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        (c * dx + s * dy, -s * dx + c * dy, yaw)
    };
    let worst = |keyframes: &[(i64, f64, f64, f64)]| {
        keyframes
            .iter()
            .map(|&(t, x, y, _)| {
                let (gx, gy, _) = relative(t);
                (x - gx).hypot(y - gy)
            })
            .fold(0.0f64, f64::max)
    };
    let (slam_map, gt_map, world_map) = (
        tmp.path().join("slam.map"),
        tmp.path().join("gt.map"),
        tmp.path().join("world.map"),
    );
    let ds = a.to_str().unwrap();
    radar_slam(&["map", "build", ds, "-o", slam_map.to_str().unwrap()]);
    radar_slam(&[
        "map",
        "build",
        ds,
        "-o",
        gt_map.to_str().unwrap(),
        "--poses",
        "gt",
    ]);
    let world_csv = a.join("gt").join("world_poses.csv");
    radar_slam(&[
        "map",
        "build",
        ds,
        "-o",
        world_map.to_str().unwrap(),
        "--poses",
        world_csv.to_str().unwrap(),
    ]);
    let slam = exported_keyframes(&slam_map, &tmp.path().join("e_slam"));
    let gt = exported_keyframes(&gt_map, &tmp.path().join("e_gt"));
    let from_world = exported_keyframes(&world_map, &tmp.path().join("e_world"));
    assert!(gt.len() > 20 && gt.len() == slam.len() && gt.len() == from_world.len());
    let (e_slam, e_gt, e_world) = (worst(&slam), worst(&gt), worst(&from_world));
    println!("largest keyframe error vs the world: SLAM {e_slam:.4} m, gt {e_gt:.5} m, world poses {e_world:.5} m");
    // the SLAM map drifts by centimetres to decimetres over 20 s; surveyed maps hold the
    // reference to its CSV precision (6 decimals, chained for gt)
    assert!(e_gt < 1e-3 && e_world < 1e-4, "{e_gt} {e_world}");
    assert!(
        e_slam > 10.0 * e_gt,
        "the SLAM map is as exact as the survey? {e_slam}"
    );

    // bad reference trajectories: a clear error naming the file, non-zero exit, no map
    let missing = tmp.path().join("missing.csv");
    let short = tmp.path().join("short.csv");
    let text = std::fs::read_to_string(&world_csv).unwrap();
    let rows: Vec<&str> = text.lines().take(5).collect();
    std::fs::write(&short, rows.join("\n") + "\n").unwrap();
    for (poses, says) in [
        (missing.to_str().unwrap(), "missing.csv"),
        (short.to_str().unwrap(), "keyframes"),
    ] {
        let out_map = tmp.path().join("bad.map");
        let out = Command::new(env!("CARGO_BIN_EXE_radar-slam"))
            .args([
                "map",
                "build",
                ds,
                "-o",
                out_map.to_str().unwrap(),
                "--poses",
                poses,
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "--poses {poses} accepted");
        assert!(err.contains(says), "--poses {poses}: {err}");
        assert!(!out_map.exists(), "a map was written from --poses {poses}");
    }
}
