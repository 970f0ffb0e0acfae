//! The map store on real simulated keyframes: round trip, crash safety (an interrupted save
//! and a killed saving process leave the previous map intact), typed errors naming the file.

use std::path::Path;
use std::time::{Duration, Instant};

use nalgebra::Matrix3;
use radar_io::Pose2;
use radar_map::{EdgeKind, Keyframe, KeyframeScan, Map, MapEdge, MapError, Session};
use radar_sim::{SimConfig, Simulator};
use radar_slam::{KeypointPlaces, PlaceRecognition, PlaceRecognitionConfig};

/// A map of `n` keyframes from a short simulated drive (every 4th scan), session `name`.
fn simulated_map(n: usize, name: &str) -> Map {
    simulated_map_with(n, name, PlaceRecognitionConfig::default())
}

/// [`simulated_map`] described with `config`.
fn simulated_map_with(n: usize, name: &str, config: PlaceRecognitionConfig) -> Map {
    let sim = Simulator::new(SimConfig::quick(n as f64 + 1.0, 5, 2.0)).unwrap();
    let mut places = KeypointPlaces::new(&config).unwrap();
    let mut map = Map::new(config);
    map.sessions.push(Session {
        id: 0,
        name: name.into(),
        source: "simulated".into(),
        scans: sim.len(),
        first_radar_timestamp: sim.scan_times(0).0,
        last_radar_timestamp: sim.scan_times(sim.len() - 1).0,
        surveyed: false,
    });
    let p0 = sim.scan_pose(0);
    for (i, k) in (0..sim.len()).step_by(4).take(n).enumerate() {
        let s = sim.scan(k);
        // the gt twist of the sweep (the increment into the scan over its time)
        let twist = match k {
            0 => [0.0; 3],
            _ => radar_keypoints::motion::velocity_of(
                &(sim.scan_pose(k - 1).inverse() * s.pose),
                (sim.scan_times(k).1 - sim.scan_times(k - 1).1) as f64 * 1e-6,
            ),
        };
        let d = places.describe(&s.scan, twist).unwrap();
        map.keyframes.push(Keyframe {
            id: i as u32,
            session: 0,
            radar_timestamp: s.scan.first_timestamp(),
            timestamp: s.scan.mid_timestamp(),
            pose: p0.inverse() * s.pose,
            embedding: d.embedding,
            scan: d.place.scan.into(),
            twist: d.place.twist,
        });
    }
    for i in 1..map.keyframes.len() {
        let (a, b) = (map.keyframes[i - 1].pose, map.keyframes[i].pose);
        map.edges.push(MapEdge {
            kind: EdgeKind::Odometry,
            source: i as u32 - 1,
            target: i as u32,
            measurement: a.inverse() * b,
            information: Matrix3::new(400.0, 1.0, 0.5, 1.0, 300.0, 0.25, 0.5, 0.25, 9000.0),
        });
    }
    map
}

/// Runs `sql` on the map file at `path` (what another writer, or damage, does to it).
fn edit(path: &Path, sql: &str) {
    rusqlite::Connection::open(path)
        .unwrap()
        .execute_batch(sql)
        .unwrap();
}

fn assert_same(a: &Map, b: &Map) {
    assert_eq!(a.sessions, b.sessions);
    assert_eq!(a.place_recognition, b.place_recognition);
    assert_eq!(a.keyframes.len(), b.keyframes.len());
    for (x, y) in a.keyframes.iter().zip(&b.keyframes) {
        assert_eq!(
            (x.id, x.session, x.radar_timestamp, x.timestamp),
            (y.id, y.session, y.radar_timestamp, y.timestamp)
        );
        assert_eq!(x.embedding, y.embedding);
        assert!(
            a.scan(x.id).unwrap() == b.scan(y.id).unwrap(),
            "keyframe {}: the scans differ",
            x.id
        );
        assert_eq!(x.pose, y.pose);
        assert_eq!(x.twist, y.twist);
    }
    assert_eq!(a.edges, b.edges);
}

#[test]
fn a_schema_1_map_loads_with_zero_twists() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("old.map");
    let map = simulated_map(3, "old");
    assert!(
        map.keyframes[2].twist[0] > 0.1,
        "{:?}",
        map.keyframes[2].twist
    );
    map.save(&path).unwrap();
    // what a version 1 writer left: no twist columns
    let conn = rusqlite::Connection::open(&path).unwrap();
    for c in ["vx", "vy", "omega"] {
        conn.execute_batch(&format!("ALTER TABLE keyframes DROP COLUMN {c}"))
            .unwrap();
    }
    conn.execute(
        "UPDATE meta SET value = '1' WHERE key = 'schema_version'",
        [],
    )
    .unwrap();
    drop(conn);
    let back = Map::load(&path).unwrap();
    assert_eq!(
        back.summary(None).unwrap().schema_version,
        radar_map::SCHEMA_VERSION
    );
    assert!(back.keyframes.iter().all(|k| k.twist == [0.0; 3]));
    let mut zeroed = map.clone();
    zeroed.keyframes.iter_mut().for_each(|k| k.twist = [0.0; 3]);
    assert_same(&zeroed, &back);
}

#[test]
fn a_map_written_before_the_embedding_settings_existed_is_queried_with_its_own_embedding() {
    let legacy = radar_keypoints::RingSectorConfig::LEGACY;
    let config = PlaceRecognitionConfig::default().with_embedding(&legacy);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("old.map");
    let map = simulated_map_with(3, "old", config.clone());
    map.save(&path).unwrap();
    // what a writer before the keys existed left in meta.place_recognition
    let conn = rusqlite::Connection::open(&path).unwrap();
    let text: String = conn
        .query_row(
            "SELECT value FROM meta WHERE key = 'place_recognition'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    for key in [
        "embedding_rings",
        "embedding_harmonics",
        "embedding_ring_normalised",
    ] {
        assert!(
            value.as_object_mut().unwrap().remove(key).is_some(),
            "{key}"
        );
    }
    conn.execute(
        "UPDATE meta SET value = ?1 WHERE key = 'place_recognition'",
        [value.to_string()],
    )
    .unwrap();
    // ... under the schema version it wrote; the current version requires every key
    let set_version = |v: &str| {
        conn.execute(
            "UPDATE meta SET value = ?1 WHERE key = 'schema_version'",
            [v],
        )
        .unwrap()
    };
    set_version(&radar_map::SCHEMA_VERSION.to_string());
    let err = Map::load(&path).unwrap_err().to_string();
    assert!(
        err.contains("place_recognition: missing key `embedding_"),
        "{err}"
    );
    set_version("2");
    drop(conn);
    let back = Map::load(&path).unwrap();
    assert_eq!(back.place_recognition, config);
    assert_eq!(back.place_recognition.ring_sector(), legacy);
    // a query described with the loaded settings compares with the stored embeddings; the
    // current default would describe the same scan with another embedding altogether
    let sim = Simulator::new(SimConfig::quick(4.0, 5, 2.0)).unwrap();
    let scan = sim.scan(0).scan;
    let again = KeypointPlaces::new(&back.place_recognition)
        .unwrap()
        .describe(&scan, [0.0; 3])
        .unwrap()
        .embedding;
    assert_eq!(again, back.keyframes[0].embedding);
    let current = KeypointPlaces::new(&PlaceRecognitionConfig::default())
        .unwrap()
        .describe(&scan, [0.0; 3])
        .unwrap()
        .embedding;
    assert_ne!(current.len(), again.len());
}

#[test]
fn a_saved_map_loads_back_exactly_and_summarises() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("street.map");
    let map = simulated_map(6, "street");
    map.save(&path).unwrap();
    let back = Map::load(&path).unwrap();
    assert_same(&map, &back);
    let s = back.summary(Some(&path)).unwrap();
    assert_eq!(s.keyframes, 6);
    assert_eq!(s.edges, [5, 0, 0]);
    assert!(s.file_bytes > s.scan_bytes as u64 && s.scan_bytes > 6 * 5_000);
    assert!(s.sessions[0].path_m > 1.0, "{:?}", s.sessions[0]);
    assert!(s.extent_m[2] > s.extent_m[0]);
    // a standard SQLite reader sees the tables
    let conn = rusqlite::Connection::open(&path).unwrap();
    let n: i64 = conn
        .query_row("SELECT count(*) FROM keyframes", [], |r| r.get(0))
        .unwrap();
    assert_eq!(n, 6);
}

#[test]
fn an_interrupted_save_leaves_the_previous_map_intact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("street.map");
    let old = simulated_map(4, "old");
    old.save(&path).unwrap();
    let new = simulated_map(8, "new");
    let err = new
        .save_with_progress(&path, &mut |written| written < 5)
        .unwrap_err();
    assert!(
        matches!(err, MapError::Interrupted { keyframes: 5, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("street.map"), "{err}");
    assert_same(&old, &Map::load(&path).unwrap());
    // no temporary file is left behind
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "{left:?}");
    new.save(&path).unwrap();
    assert_same(&new, &Map::load(&path).unwrap());
}

/// Not a test on its own: the child process of the test below, which saves maps in a loop
/// until it is killed.
#[test]
fn crash_child_saves_until_killed() {
    let Ok(path) = std::env::var("RADAR_MAP_CRASH_CHILD") else {
        return;
    };
    let map = simulated_map(12, "new");
    loop {
        map.save_with_progress(Path::new(&path), &mut |_| {
            std::thread::sleep(Duration::from_millis(20));
            true
        })
        .unwrap();
    }
}

#[test]
fn a_saving_process_killed_mid_save_leaves_a_loadable_map() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("street.map");
    let old = simulated_map(4, "old");
    old.save(&path).unwrap();
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "crash_child_saves_until_killed", "--nocapture"])
        .env("RADAR_MAP_CRASH_CHILD", &path)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // wait until the child is writing its temporary file, then kill it mid-save
    let started = Instant::now();
    let writing = || {
        std::fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .any(|e| e.file_name().to_string_lossy().contains(".tmp-"))
    };
    while !writing() {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "child never saved"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(60));
    child.kill().unwrap();
    child.wait().unwrap();
    let back = Map::load(&path).unwrap();
    // either the old map or a complete new one, never a mix
    match back.sessions[0].name.as_str() {
        "old" => assert_same(&old, &back),
        "new" => assert_eq!(back.keyframes.len(), 12),
        other => panic!("unexpected session {other}"),
    }
}

#[test]
fn bad_files_give_errors_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.map");
    let e = Map::load(&missing).unwrap_err().to_string();
    assert!(e.contains("missing.map"), "{e}");
    let garbage = dir.path().join("garbage.map");
    std::fs::write(&garbage, vec![7u8; 4096]).unwrap();
    let e = Map::load(&garbage).unwrap_err().to_string();
    assert!(
        e.contains("garbage.map") && e.contains("not a radar map"),
        "{e}"
    );
    // a newer schema is refused with both versions
    let newer = dir.path().join("newer.map");
    simulated_map(2, "x").save(&newer).unwrap();
    edit(
        &newer,
        "UPDATE meta SET value = '99' WHERE key = 'schema_version'",
    );
    let e = Map::load(&newer).unwrap_err();
    assert!(matches!(e, MapError::Version { found: 99, .. }), "{e}");
    // a dangling edge is found on save, before anything is written
    let mut bad = simulated_map(2, "x");
    bad.edges[0].target = 9;
    let e = bad
        .save(&dir.path().join("bad.map"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.map") && e.contains("edge 0"), "{e}");
    assert!(!dir.path().join("bad.map").exists());
    let _ = Pose2::identity();
}

#[test]
fn a_loaded_map_reads_its_scans_from_the_file_and_survives_being_saved_over_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("street.map");
    let map = simulated_map(6, "street");
    map.save(&path).unwrap();
    let back = Map::load(&path).unwrap();
    // nothing but the poses, embeddings and edges is decoded at load
    assert!(back
        .keyframes
        .iter()
        .all(|k| matches!(k.scan, KeyframeScan::Stored { .. })));
    assert_eq!(
        back.summary(None).unwrap().scan_bytes,
        map.summary(None).unwrap().scan_bytes
    );
    // an update saved over the file it was loaded from (what --update-map does): the
    // stored scans are copied across, and still readable from the replaced file
    let mut updated = back.clone();
    updated.keyframes[0].pose = Pose2::new(nalgebra::Vector2::new(1.0, 2.0), 0.0);
    updated.save(&path).unwrap();
    assert_same(&map, &back);
    let again = Map::load(&path).unwrap();
    let mut expected = map.clone();
    expected.keyframes[0].pose = updated.keyframes[0].pose;
    assert_same(&expected, &again);
    // a map that must outlive its file reads every scan first
    let mut owned = Map::load(&path).unwrap();
    owned.load_scans().unwrap();
    std::fs::remove_file(&path).unwrap();
    let elsewhere = dir.path().join("copy.map");
    owned.save(&elsewhere).unwrap();
    assert_same(&expected, &Map::load(&elsewhere).unwrap());
}

#[test]
fn a_damaged_scan_is_an_error_naming_the_file_and_keyframe() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("street.map");
    simulated_map(4, "street").save(&path).unwrap();
    // a PNG signature with nothing valid after it: found when the scan is read
    edit(
        &path,
        "UPDATE keyframes SET scan_png = X'89504E470D0A1A0A00000000' WHERE id = 2",
    );
    let map = Map::load(&path).unwrap();
    assert!(map.scan(1).is_ok());
    let e = map.scan(2).unwrap_err().to_string();
    assert!(e.contains("street.map") && e.contains("keyframe2"), "{e}");
    // not a PNG at all, and a file rewritten in place since the load (keyframe 0's row now
    // another scan): errors naming the file, not another keyframe's scan
    edit(
        &path,
        "UPDATE keyframes SET scan_png = X'00010203' WHERE id = 3;
         UPDATE keyframes SET radar_timestamp = radar_timestamp + 1 WHERE id = 0;",
    );
    let e = map.scan(3).unwrap_err().to_string();
    assert!(e.contains("street.map") && e.contains("keyframe3"), "{e}");
    let e = map.scan(0).unwrap_err().to_string();
    assert!(
        e.contains("street.map") && e.contains("changed since it was loaded"),
        "{e}"
    );
}

#[test]
fn a_session_described_otherwise_is_refused_even_when_its_embeddings_are_as_long() {
    // 20 normalised rings x 6 harmonics and the earlier embedding both give 140 values
    let legacy = radar_keypoints::RingSectorConfig::LEGACY;
    let old = PlaceRecognitionConfig::default().with_embedding(&legacy);
    let normalised = PlaceRecognitionConfig {
        embedding_ring_normalised: true,
        ..old.clone()
    };
    let session_of = |config: &PlaceRecognitionConfig| {
        let m = simulated_map_with(3, "day 2", config.clone());
        radar_map::SessionData {
            session: m.sessions[0].clone(),
            keyframe_frames: (0..m.keyframes.len()).map(|i| 4 * i).collect(),
            keyframes: m.keyframes,
            edges: m.edges,
            place_recognition: config.clone(),
        }
    };
    let mut map = simulated_map_with(3, "day 1", old.clone());
    let before = map.clone();
    let other = session_of(&normalised);
    assert_eq!(
        other.keyframes[0].embedding.len(),
        map.keyframes[0].embedding.len()
    );
    let err = map
        .add_session(other, &Pose2::identity())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("embedding_ring_normalised") && !err.contains("embedding_rings"),
        "{err}"
    );
    assert_eq!(map, before, "a refused session changes nothing");
    // acceptance bars are not part of the description
    let same = PlaceRecognitionConfig {
        min_inliers: 12,
        ..old.clone()
    };
    assert_eq!(
        map.add_session(session_of(&same), &Pose2::identity())
            .unwrap(),
        1
    );
    assert_eq!(map.keyframes.len(), 6);
}

#[test]
fn a_surveyed_session_is_stored_and_older_files_have_none() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("surveyed.map");
    let mut map = simulated_map(3, "survey");
    map.sessions[0].surveyed = true;
    map.save(&path).unwrap();
    let back = Map::load(&path).unwrap();
    assert!(back.sessions[0].surveyed);
    assert_same(&map, &back);
    // from version 3 the column is the schema: its absence is damage, named
    edit(&path, "ALTER TABLE sessions DROP COLUMN surveyed");
    let err = Map::load(&path).unwrap_err().to_string();
    assert!(
        err.contains("surveyed.map") && err.contains("sessions.surveyed missing"),
        "{err}"
    );
    // what a version 2 writer left: no session surveyed
    edit(
        &path,
        "UPDATE meta SET value = '2' WHERE key = 'schema_version'",
    );
    let back = Map::load(&path).unwrap();
    assert!(!back.sessions[0].surveyed);
}
