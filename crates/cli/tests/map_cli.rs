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
