//! The map and its file: one SQLite database, versioned schema, written atomically.
//!
//! ## File format (schema version 3)
//!
//! ```sql
//! meta(key TEXT PRIMARY KEY, value TEXT)          -- format = 'radar-map', schema_version = '3',
//!                                                 -- conventions, place_recognition (JSON)
//! sessions(id INTEGER PRIMARY KEY, name TEXT, source TEXT, scans INTEGER,
//!          first_radar_timestamp INTEGER, last_radar_timestamp INTEGER,
//!          surveyed INTEGER)  -- 1: keyframe poses from a reference trajectory
//! keyframes(id INTEGER PRIMARY KEY, session INTEGER REFERENCES sessions(id),
//!           radar_timestamp INTEGER, timestamp INTEGER, x REAL, y REAL, yaw REAL,
//!           embedding BLOB,   -- f32 little-endian, L2-normalised
//!           scan_png BLOB,    -- the compact polar scan, radar-io's Oxford PNG codec
//!           range_resolution_m REAL,  -- its bin size (the PNG does not carry it)
//!           vx REAL, vy REAL, omega REAL)  -- body twist during its sweep (m/s, rad/s)
//! edges(id INTEGER PRIMARY KEY, kind TEXT, source INTEGER REFERENCES keyframes(id),
//!       target INTEGER REFERENCES keyframes(id), x REAL, y REAL, yaw REAL,
//!       info_xx, info_xy, info_xyaw, info_yy, info_yyaw, info_yawyaw REAL)
//! ```
//!
//! Poses are map-frame `T_map_keyframe` (x, y metres, yaw radians, x forward, y right, yaw
//! positive = right turn; DESIGN.md section 2); the map frame is the first session's first
//! scan's frame. Edges are between-measurements `T_source_target` with their 3x3 information
//! (inverse covariance over x, y, yaw). Timestamps are UNIX microseconds. `sqlite3 map.db
//! 'select * from sessions'` reads it.
//!
//! Version 1 (before the twist columns) is read with zero twists: its keyframes are
//! registered without their own motion compensation. Version 2 (before sessions were
//! marked `surveyed`: none is) without the place embedding's settings in
//! `meta.place_recognition` (files written before they were stored) is read with the earlier
//! embedding (`radar_keypoints::RingSectorConfig::LEGACY`) and slant height 0, so its
//! queries still compare with its stored embeddings; version 3 must carry every key. A
//! build that reads only older versions refuses a newer map with a version error.
//!
//! Memory: [`Map::load`] decodes the sessions, poses, embeddings and edges and leaves each
//! keyframe's compact scan in the file ([`KeyframeScan::Stored`], read by [`Map::scan`]
//! when a registration needs it), so a map costs about 1 kB of memory per keyframe, not the
//! 60 kB (compressed) to 100 kB (decoded) of its scan. On the simulated 9 km route (3407
//! keyframes, 209 MB): `map info` 1.5-2.0 s and 324 MB -> 0.05-0.11 s and 12.5 MB, a
//! localisation of 479 scans against it 428 -> 122 MB peak RSS, the same output.
//!
//! Crash safety: [`Map::save`] writes a complete new database into a temporary file beside
//! the map (one transaction), syncs it, and renames it over the map, so a reader or a crash
//! at any moment sees either the previous map or the new one, never a mix.

use std::path::{Path, PathBuf};

use nalgebra::Matrix3;
use radar_io::{PolarScan, Pose2, TimestampUs};
use radar_slam::PlaceRecognitionConfig;
use rusqlite::{params, Connection, OpenFlags, OptionalExtension};
use serde::Serialize;

use crate::error::{MapError, Result};

/// The schema version this build writes and the newest it reads.
pub const SCHEMA_VERSION: i64 = 3;

/// The `meta.format` value of a radar map.
pub const FORMAT: &str = "radar-map";

/// One drive that contributed to the map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Session {
    /// Session number (0 = the session that defined the map frame).
    pub id: u32,
    /// A name (by default the dataset folder's name).
    pub name: String,
    /// Where the scans came from (the dataset path as given).
    pub source: String,
    /// Scans processed in the session.
    pub scans: usize,
    /// First-row timestamp of the session's first scan, UNIX us.
    pub first_radar_timestamp: TimestampUs,
    /// First-row timestamp of its last scan, UNIX us.
    pub last_radar_timestamp: TimestampUs,
    /// Its keyframe poses come from a reference trajectory (`map build --poses`: an INS, a
    /// survey, a dataset's ground truth), not from its own SLAM estimate: a merge holds
    /// them ([`crate::OptimiseConfig::surveyed_std_m`]) and fits later sessions to them.
    pub surveyed: bool,
}

/// A map keyframe: where it is, what it looks like, and what registration needs.
#[derive(Debug, Clone, PartialEq)]
pub struct Keyframe {
    /// Keyframe number: its index in [`Map::keyframes`].
    pub id: u32,
    /// The session it came from ([`Session::id`]).
    pub session: u32,
    /// First-row timestamp of its scan (the PNG name), UNIX us.
    pub radar_timestamp: TimestampUs,
    /// Its scan's mid-time, UNIX us.
    pub timestamp: TimestampUs,
    /// `T_map_keyframe`, metres and radians.
    pub pose: Pose2,
    /// L2-normalised place embedding (cosine similarity).
    pub embedding: Vec<f32>,
    /// The compact polar scan kept for registration (power max-pooled over range bins, as
    /// `radar_slam::KeypointPlaces` keeps it): in memory, or left in the map file until
    /// [`Map::scan`] reads it.
    pub scan: KeyframeScan,
    /// Body twist the scan was swept at, `(vx, vy, omega)`: m/s, m/s, rad/s, sensor frame
    /// (zeros in maps of schema version 1, which did not store it).
    pub twist: [f64; 3],
}

/// A keyframe's compact scan: decoded in memory, or still in the map file it was loaded
/// from. [`Map::load`] leaves every scan in the file (a map's memory is then its poses,
/// embeddings and edges, about 1 kB per keyframe instead of about 100 kB with the scans),
/// and the localiser reads the few it registers against through [`Map::scan`].
#[derive(Debug, Clone, PartialEq)]
pub enum KeyframeScan {
    /// In memory (a session being recorded or merged).
    Loaded(PolarScan),
    /// In the file the map was loaded from (the map's, so a keyframe moved to another map
    /// keeps its scan only as [`KeyframeScan::Loaded`]): its keyframe row `row`,
    /// `png_bytes` long.
    Stored {
        /// The keyframe's id in that file.
        row: u32,
        /// Size of its PNG, bytes.
        png_bytes: usize,
    },
}

impl From<PolarScan> for KeyframeScan {
    fn from(scan: PolarScan) -> Self {
        KeyframeScan::Loaded(scan)
    }
}

/// The map file a loaded map reads its stored scans from (a read-only connection kept
/// open: a save that renames a new file over it leaves this one readable).
struct ScanFile {
    path: PathBuf,
    conn: std::sync::Mutex<Connection>,
}

impl std::fmt::Debug for ScanFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ScanFile")
            .field("path", &self.path)
            .finish()
    }
}

impl ScanFile {
    /// The PNG bytes and range resolution of keyframe row `row`, which must still be the
    /// keyframe of `radar_timestamp` (a file rewritten in place since the load is an error,
    /// not another keyframe's scan).
    fn png(&self, row: u32, radar_timestamp: TimestampUs) -> Result<(Vec<u8>, f64)> {
        let conn = self.conn.lock().map_err(|_| {
            MapError::Invalid(format!("{}: connection poisoned", self.path.display()))
        })?;
        let (png, range_resolution, ts): (Vec<u8>, f64, TimestampUs) = conn
            .query_row(
                "SELECT scan_png, range_resolution_m, radar_timestamp FROM keyframes WHERE id = ?1",
                [row],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .map_err(|e| {
                MapError::sqlite(&self.path, &format!("reading keyframe {row}'s scan"), e)
            })?;
        if ts != radar_timestamp {
            return Err(MapError::format(
                &self.path,
                format!(
                    "keyframe {row} is scan {ts}, not {radar_timestamp}: the file changed since it was loaded"
                ),
            ));
        }
        Ok((png, range_resolution))
    }

    /// The decoded scan of keyframe row `row` (of `radar_timestamp`).
    fn scan(&self, row: u32, radar_timestamp: TimestampUs) -> Result<PolarScan> {
        let (png, range_resolution) = self.png(row, radar_timestamp)?;
        let source = PathBuf::from(format!("{}#keyframe{row}", self.path.display()));
        let mut scan = PolarScan::from_png_bytes(&png, &source)?;
        scan.range_resolution = range_resolution;
        Ok(scan)
    }
}

/// What a map edge measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeKind {
    /// Chained odometry between consecutive keyframes of one session.
    Odometry,
    /// A verified loop closure within one session.
    LoopClosure,
    /// A verified closure between keyframes of two sessions.
    InterSession,
}

impl EdgeKind {
    /// The name stored in the file.
    pub fn name(self) -> &'static str {
        match self {
            EdgeKind::Odometry => "odometry",
            EdgeKind::LoopClosure => "loop_closure",
            EdgeKind::InterSession => "inter_session",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "odometry" => EdgeKind::Odometry,
            "loop_closure" => EdgeKind::LoopClosure,
            "inter_session" => EdgeKind::InterSession,
            _ => return None,
        })
    }
}

/// A pose-graph edge between two keyframes.
#[derive(Debug, Clone, PartialEq)]
pub struct MapEdge {
    /// What it measures.
    pub kind: EdgeKind,
    /// Source keyframe id.
    pub source: u32,
    /// Target keyframe id.
    pub target: u32,
    /// `T_source_target`, metres and radians.
    pub measurement: Pose2,
    /// Information (inverse covariance) over (x, y, yaw) of the measurement.
    pub information: Matrix3<f64>,
}

/// A radar map: sessions, keyframes in the map frame, and the pose graph joining them.
#[derive(Debug, Clone)]
pub struct Map {
    /// The place recognition settings the embeddings and compact scans were made with
    /// (localisation and merging must use the same).
    pub place_recognition: PlaceRecognitionConfig,
    /// Sessions, by id (index = id).
    pub sessions: Vec<Session>,
    /// Keyframes, by id (index = id).
    pub keyframes: Vec<Keyframe>,
    /// Pose-graph edges.
    pub edges: Vec<MapEdge>,
    /// Where [`KeyframeScan::Stored`] scans are read from (set by [`Map::load`]).
    scan_file: Option<std::sync::Arc<ScanFile>>,
}

/// Maps are equal when their contents are, a keyframe's scan compared as it is held (a
/// loaded scan and the same scan still stored in a file differ), and when their stored
/// scans come from the same file path.
impl PartialEq for Map {
    fn eq(&self, other: &Self) -> bool {
        self.place_recognition == other.place_recognition
            && self.sessions == other.sessions
            && self.keyframes == other.keyframes
            && self.edges == other.edges
            && self.scan_file.as_ref().map(|f| &f.path) == other.scan_file.as_ref().map(|f| &f.path)
    }
}

/// Per-session figures of [`MapSummary`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionSummary {
    /// The session.
    #[serde(flatten)]
    pub session: Session,
    /// Its keyframes in the map.
    pub keyframes: usize,
    /// Keyframe path length, metres.
    pub path_m: f64,
}

/// What `radar-slam map info` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapSummary {
    /// Schema version of the map as held (this build's [`SCHEMA_VERSION`]: an older file is
    /// read into it, and written as it when saved).
    pub schema_version: i64,
    /// Sessions with their keyframe counts.
    pub sessions: Vec<SessionSummary>,
    /// Keyframes in all.
    pub keyframes: usize,
    /// Edges by kind: odometry, loop closure, inter-session.
    pub edges: [usize; 3],
    /// Extent of the keyframe positions in the map frame: `[min_x, min_y, max_x, max_y]`, m.
    pub extent_m: [f64; 4],
    /// Size of the file on disk, bytes (0 for a map not yet saved).
    pub file_bytes: u64,
    /// Stored compact scans, bytes (compressed).
    pub scan_bytes: usize,
}

impl Map {
    /// An empty map whose keyframes will be described with `place_recognition`.
    pub fn new(place_recognition: PlaceRecognitionConfig) -> Self {
        Map {
            place_recognition,
            sessions: Vec::new(),
            keyframes: Vec::new(),
            edges: Vec::new(),
            scan_file: None,
        }
    }

    /// Keyframe `id`'s compact scan: borrowed when in memory, read from the map file when
    /// stored there (about a millisecond; callers that use a scan often keep what they make
    /// of it). Errors name the file when the row is missing or its PNG is damaged.
    pub fn scan(&self, id: u32) -> Result<std::borrow::Cow<'_, PolarScan>> {
        let k = self
            .keyframes
            .get(id as usize)
            .ok_or_else(|| MapError::Invalid(format!("no keyframe {id}")))?;
        match &k.scan {
            KeyframeScan::Loaded(scan) => Ok(std::borrow::Cow::Borrowed(scan)),
            KeyframeScan::Stored { row, .. } => Ok(std::borrow::Cow::Owned(
                self.scan_file(id)?.scan(*row, k.radar_timestamp)?,
            )),
        }
    }

    /// The file keyframe `id`'s stored scan is in.
    fn scan_file(&self, id: u32) -> Result<&ScanFile> {
        self.scan_file.as_deref().ok_or_else(|| {
            MapError::Invalid(format!(
                "keyframe {id}: its scan is stored in a map file this map was not loaded from"
            ))
        })
    }

    /// Reads every stored scan into memory (for a map that must outlive its file).
    pub fn load_scans(&mut self) -> Result<()> {
        for id in 0..self.keyframes.len() {
            if matches!(self.keyframes[id].scan, KeyframeScan::Stored { .. }) {
                let scan = self.scan(id as u32)?.into_owned();
                self.keyframes[id].scan = KeyframeScan::Loaded(scan);
            }
        }
        Ok(())
    }

    /// Checks ids and references: keyframe and session ids are their indices, every
    /// keyframe's session and every edge's keyframes exist, embeddings have one length.
    pub fn validate(&self, path: &Path) -> Result<()> {
        for (i, s) in self.sessions.iter().enumerate() {
            if s.id as usize != i {
                return Err(MapError::format(
                    path,
                    format!("session {i} has id {}", s.id),
                ));
            }
        }
        let dim = self.keyframes.first().map_or(0, |k| k.embedding.len());
        for (i, k) in self.keyframes.iter().enumerate() {
            if k.id as usize != i {
                return Err(MapError::format(
                    path,
                    format!("keyframe {i} has id {}", k.id),
                ));
            }
            if k.session as usize >= self.sessions.len() {
                return Err(MapError::format(
                    path,
                    format!("keyframe {i}: session {} does not exist", k.session),
                ));
            }
            if !k.twist.iter().all(|v| v.is_finite()) {
                return Err(MapError::format(
                    path,
                    format!("keyframe {i}: twist {:?} is not finite", k.twist),
                ));
            }
            if k.embedding.len() != dim {
                return Err(MapError::format(
                    path,
                    format!(
                        "keyframe {i}: embedding of {} values, keyframe 0 has {dim}",
                        k.embedding.len()
                    ),
                ));
            }
        }
        for (i, e) in self.edges.iter().enumerate() {
            if e.source as usize >= self.keyframes.len()
                || e.target as usize >= self.keyframes.len()
            {
                return Err(MapError::format(
                    path,
                    format!(
                        "edge {i}: keyframes {} -> {} of {}",
                        e.source,
                        e.target,
                        self.keyframes.len()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Figures for `map info` (`file_bytes` from `path` when it exists).
    pub fn summary(&self, path: Option<&Path>) -> Result<MapSummary> {
        let mut extent = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for k in &self.keyframes {
            let v = k.pose.translation.vector;
            extent = [
                extent[0].min(v.x),
                extent[1].min(v.y),
                extent[2].max(v.x),
                extent[3].max(v.y),
            ];
        }
        if self.keyframes.is_empty() {
            extent = [0.0; 4];
        }
        let sessions = self
            .sessions
            .iter()
            .map(|s| {
                let kfs: Vec<&Keyframe> = self
                    .keyframes
                    .iter()
                    .filter(|k| k.session == s.id)
                    .collect();
                let path_m = kfs
                    .windows(2)
                    .map(|w| (w[1].pose.translation.vector - w[0].pose.translation.vector).norm())
                    .sum();
                SessionSummary {
                    session: s.clone(),
                    keyframes: kfs.len(),
                    path_m,
                }
            })
            .collect();
        let mut edges = [0usize; 3];
        for e in &self.edges {
            edges[e.kind as usize] += 1;
        }
        let mut scan_bytes = 0;
        for k in &self.keyframes {
            scan_bytes += match &k.scan {
                KeyframeScan::Loaded(scan) => scan.to_png_bytes()?.len(),
                KeyframeScan::Stored { png_bytes, .. } => *png_bytes,
            };
        }
        let file_bytes = match path {
            Some(p) => std::fs::metadata(p).map(|m| m.len()).unwrap_or(0),
            None => 0,
        };
        Ok(MapSummary {
            schema_version: SCHEMA_VERSION,
            sessions,
            keyframes: self.keyframes.len(),
            edges,
            extent_m: extent,
            file_bytes,
            scan_bytes,
        })
    }

    /// Saves the map to `path` atomically (see the module documentation).
    pub fn save(&self, path: &Path) -> Result<()> {
        self.save_with_progress(path, &mut |_| true)
    }

    /// As [`Map::save`], calling `progress(keyframes written)` after each keyframe; when it
    /// returns false the save stops, the temporary file is removed, the map at `path` is
    /// left as it was and [`MapError::Interrupted`] is returned.
    pub fn save_with_progress(
        &self,
        path: &Path,
        progress: &mut dyn FnMut(usize) -> bool,
    ) -> Result<()> {
        self.validate(path)?;
        let tmp = temporary_path(path);
        if tmp.exists() {
            std::fs::remove_file(&tmp).map_err(|e| MapError::io(&tmp, e))?;
        }
        let result = self.write_database(path, &tmp, progress);
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
            return result;
        }
        // durable before it replaces the old map, then the rename itself
        let file = std::fs::File::open(&tmp).map_err(|e| MapError::io(&tmp, e))?;
        file.sync_all().map_err(|e| MapError::io(&tmp, e))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(|e| MapError::io(path, e))?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            if let Ok(d) = std::fs::File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }

    fn write_database(
        &self,
        path: &Path,
        tmp: &Path,
        progress: &mut dyn FnMut(usize) -> bool,
    ) -> Result<()> {
        let sql = |context: &str| {
            let context = context.to_string();
            move |e| MapError::sqlite(tmp, &context, e)
        };
        let mut conn = Connection::open(tmp).map_err(sql("creating the database"))?;
        conn.execute_batch(SCHEMA)
            .map_err(sql("creating the schema"))?;
        let tx = conn
            .transaction()
            .map_err(sql("starting the transaction"))?;
        {
            let mut meta = tx
                .prepare("INSERT INTO meta (key, value) VALUES (?1, ?2)")
                .map_err(sql("preparing meta"))?;
            let pr = serde_json::to_string(&self.place_recognition)
                .map_err(|e| MapError::format(path, e.to_string()))?;
            for (k, v) in [
                ("format", FORMAT.to_string()),
                ("schema_version", SCHEMA_VERSION.to_string()),
                ("conventions", CONVENTIONS.to_string()),
                ("place_recognition", pr),
            ] {
                meta.execute(params![k, v]).map_err(sql("writing meta"))?;
            }
            let mut ins = tx
                .prepare(
                    "INSERT INTO sessions (id, name, source, scans, first_radar_timestamp, \
                     last_radar_timestamp, surveyed) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
                )
                .map_err(sql("preparing sessions"))?;
            for s in &self.sessions {
                ins.execute(params![
                    s.id,
                    s.name,
                    s.source,
                    s.scans as i64,
                    s.first_radar_timestamp,
                    s.last_radar_timestamp,
                    s.surveyed as i64
                ])
                .map_err(sql("writing a session"))?;
            }
            let mut ins = tx
                .prepare(
                    "INSERT INTO keyframes (id, session, radar_timestamp, timestamp, x, y, yaw, \
                     embedding, scan_png, range_resolution_m, vx, vy, omega) \
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13)",
                )
                .map_err(sql("preparing keyframes"))?;
            for (n, k) in self.keyframes.iter().enumerate() {
                let v = k.pose.translation.vector;
                let emb: Vec<u8> = k.embedding.iter().flat_map(|x| x.to_le_bytes()).collect();
                // a stored scan is copied from the loaded file as it is, not decoded
                let (png, range_resolution) = match &k.scan {
                    KeyframeScan::Loaded(scan) => (scan.to_png_bytes()?, scan.range_resolution),
                    KeyframeScan::Stored { row, .. } => {
                        self.scan_file(k.id)?.png(*row, k.radar_timestamp)?
                    }
                };
                ins.execute(params![
                    k.id,
                    k.session,
                    k.radar_timestamp,
                    k.timestamp,
                    v.x,
                    v.y,
                    k.pose.rotation.angle(),
                    emb,
                    png,
                    range_resolution,
                    k.twist[0],
                    k.twist[1],
                    k.twist[2]
                ])
                .map_err(sql("writing a keyframe"))?;
                if !progress(n + 1) {
                    return Err(MapError::Interrupted {
                        path: path.to_path_buf(),
                        keyframes: n + 1,
                    });
                }
            }
            let mut ins = tx
                .prepare(
                    "INSERT INTO edges (kind, source, target, x, y, yaw, info_xx, info_xy, \
                     info_xyaw, info_yy, info_yyaw, info_yawyaw) \
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)",
                )
                .map_err(sql("preparing edges"))?;
            for e in &self.edges {
                let v = e.measurement.translation.vector;
                let i = &e.information;
                ins.execute(params![
                    e.kind.name(),
                    e.source,
                    e.target,
                    v.x,
                    v.y,
                    e.measurement.rotation.angle(),
                    i[(0, 0)],
                    i[(0, 1)],
                    i[(0, 2)],
                    i[(1, 1)],
                    i[(1, 2)],
                    i[(2, 2)]
                ])
                .map_err(sql("writing an edge"))?;
            }
        }
        tx.commit().map_err(sql("committing"))?;
        conn.close()
            .map_err(|(_, e)| MapError::sqlite(tmp, "closing", e))?;
        Ok(())
    }

    /// Loads a map written by [`Map::save`].
    pub fn load(path: &Path) -> Result<Map> {
        if !path.is_file() {
            return Err(MapError::io(
                path,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such map file"),
            ));
        }
        let sql = |context: &str| {
            let context = context.to_string();
            move |e| MapError::sqlite(path, &context, e)
        };
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(sql("opening"))?;
        let meta = |key: &str| -> Result<Option<String>> {
            conn.query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
                .optional()
                .map_err(|e| match e {
                    rusqlite::Error::SqliteFailure(f, _)
                        if f.code == rusqlite::ErrorCode::NotADatabase =>
                    {
                        MapError::format(path, "not a radar map (not an SQLite database)")
                    }
                    e => MapError::sqlite(path, "reading meta (is this a radar map?)", e),
                })
        };
        if meta("format")?.as_deref() != Some(FORMAT) {
            return Err(MapError::format(
                path,
                "not a radar map (meta.format is not 'radar-map')",
            ));
        }
        let version: i64 = meta("schema_version")?
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| MapError::format(path, "meta.schema_version missing or not a number"))?;
        if version > SCHEMA_VERSION {
            return Err(MapError::Version {
                path: path.to_path_buf(),
                found: version,
                supported: SCHEMA_VERSION,
            });
        }
        let place_recognition: PlaceRecognitionConfig = match meta("place_recognition")? {
            Some(text) => {
                let bad = |e: serde_json::Error| {
                    MapError::format(path, format!("meta.place_recognition: {e}"))
                };
                let mut value: serde_json::Value = serde_json::from_str(&text).map_err(bad)?;
                // maps written before the key existed registered their scans in slant range
                // 0 and described their places with the earlier ring-sector embedding
                if let Some(obj) = value.as_object_mut().filter(|_| version <= 2) {
                    obj.entry("slant_height_m")
                        .or_insert(serde_json::json!(0.0));
                    let legacy = radar_keypoints::RingSectorConfig::LEGACY;
                    obj.entry("embedding_rings")
                        .or_insert(serde_json::json!(legacy.rings));
                    obj.entry("embedding_harmonics")
                        .or_insert(serde_json::json!(legacy.harmonics));
                    obj.entry("embedding_ring_normalised")
                        .or_insert(serde_json::json!(legacy.ring_normalised));
                }
                // from version 3 the writer stores every key: one missing is damage, not
                // a default (the settings decide what the stored embeddings mean)
                if let Some(obj) = value.as_object().filter(|_| version >= 3) {
                    let all = serde_json::to_value(PlaceRecognitionConfig::default())
                        .expect("the settings serialise");
                    let mut keys = all.as_object().expect("the settings are an object").keys();
                    if let Some(k) = keys.find(|k| !obj.contains_key(*k)) {
                        return Err(MapError::format(
                            path,
                            format!("meta.place_recognition: missing key `{k}`"),
                        ));
                    }
                }
                serde_json::from_value(value).map_err(bad)?
            }
            None => return Err(MapError::format(path, "meta.place_recognition missing")),
        };
        // before version 3 no session was marked surveyed; from 3 the column is the schema
        let has_surveyed: bool = conn
            .query_row(
                "SELECT COUNT(*) FROM pragma_table_info('sessions') WHERE name = 'surveyed'",
                [],
                |r| r.get::<_, i64>(0),
            )
            .map_err(sql("reading the sessions table's columns"))?
            > 0;
        if version >= 3 && !has_surveyed {
            return Err(MapError::format(path, "sessions.surveyed missing"));
        }
        let surveyed = if has_surveyed { "surveyed" } else { "0" };
        let mut st_sessions = conn
            .prepare(&format!(
                "SELECT id, name, source, scans, first_radar_timestamp, last_radar_timestamp, \
                 {surveyed} FROM sessions ORDER BY id"
            ))
            .map_err(sql("reading sessions"))?;
        let sessions = st_sessions
            .query_map([], |r| {
                Ok(Session {
                    id: r.get(0)?,
                    name: r.get(1)?,
                    source: r.get(2)?,
                    scans: r.get::<_, i64>(3)? as usize,
                    first_radar_timestamp: r.get(4)?,
                    last_radar_timestamp: r.get(5)?,
                    surveyed: r.get::<_, i64>(6)? != 0,
                })
            })
            .and_then(|rows| rows.collect::<rusqlite::Result<Vec<_>>>())
            .map_err(sql("reading sessions"))?;
        // version 1 has no twist columns: read zeros
        let twist = if version >= 2 {
            "vx, vy, omega"
        } else {
            "0.0, 0.0, 0.0"
        };
        let mut st_keyframes = conn
            .prepare(&format!(
                "SELECT id, session, radar_timestamp, timestamp, x, y, yaw, embedding, \
                 length(scan_png), range_resolution_m, {twist} FROM keyframes ORDER BY id"
            ))
            .map_err(sql("reading keyframes"))?;
        type Row = (
            u32,
            u32,
            i64,
            i64,
            f64,
            f64,
            f64,
            Vec<u8>,
            i64,
            f64,
            [f64; 3],
        );
        let rows: Vec<Row> = st_keyframes
            .query_map([], |r| {
                Ok((
                    r.get(0)?,
                    r.get(1)?,
                    r.get(2)?,
                    r.get(3)?,
                    r.get(4)?,
                    r.get(5)?,
                    r.get(6)?,
                    r.get(7)?,
                    r.get(8)?,
                    r.get(9)?,
                    [r.get(10)?, r.get(11)?, r.get(12)?],
                ))
            })
            .and_then(|rows| rows.collect::<rusqlite::Result<Vec<_>>>())
            .map_err(sql("reading keyframes"))?;
        let mut keyframes = Vec::with_capacity(rows.len());
        for (
            id,
            session,
            radar_timestamp,
            timestamp,
            x,
            y,
            yaw,
            emb,
            png_bytes,
            range_resolution,
            twist,
        ) in rows
        {
            if emb.len() % 4 != 0 {
                return Err(MapError::format(
                    path,
                    format!("keyframe {id}: embedding of {} bytes", emb.len()),
                ));
            }
            let embedding = emb
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            // the scan stays in the file, read and decoded when used (`length` reads no
            // blob: a load touches no scan)
            if !(range_resolution.is_finite() && range_resolution > 0.0) {
                return Err(MapError::format(
                    path,
                    format!("keyframe {id}: range resolution {range_resolution} m"),
                ));
            }
            let scan = KeyframeScan::Stored {
                row: id,
                png_bytes: png_bytes as usize,
            };
            keyframes.push(Keyframe {
                id,
                session,
                radar_timestamp,
                timestamp,
                pose: Pose2::new(nalgebra::Vector2::new(x, y), yaw),
                embedding,
                scan,
                twist,
            });
        }
        let mut st_edges = conn
            .prepare(
                "SELECT kind, source, target, x, y, yaw, info_xx, info_xy, info_xyaw, info_yy, \
                 info_yyaw, info_yawyaw FROM edges ORDER BY id",
            )
            .map_err(sql("reading edges"))?;
        type EdgeRow = (String, u32, u32, [f64; 9]);
        let rows: Vec<EdgeRow> = st_edges
            .query_map([], |r| {
                let mut v = [0.0; 9];
                for (k, x) in v.iter_mut().enumerate() {
                    *x = r.get(3 + k)?;
                }
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, v))
            })
            .and_then(|rows| rows.collect::<rusqlite::Result<Vec<_>>>())
            .map_err(sql("reading edges"))?;
        let mut edges = Vec::with_capacity(rows.len());
        for (kind, source, target, v) in rows {
            let kind = EdgeKind::parse(&kind)
                .ok_or_else(|| MapError::format(path, format!("edge kind {kind:?}")))?;
            edges.push(MapEdge {
                kind,
                source,
                target,
                measurement: Pose2::new(nalgebra::Vector2::new(v[0], v[1]), v[2]),
                information: Matrix3::new(v[3], v[4], v[5], v[4], v[6], v[7], v[5], v[7], v[8]),
            });
        }
        // the statements borrow the connection the map keeps for its stored scans
        drop((st_sessions, st_keyframes, st_edges));
        // a writer holding the file briefly (an in-place copy) is waited for, not an error
        conn.busy_timeout(std::time::Duration::from_secs(5))
            .map_err(sql("setting the busy timeout"))?;
        let map = Map {
            place_recognition,
            sessions,
            keyframes,
            edges,
            scan_file: Some(std::sync::Arc::new(ScanFile {
                path: path.to_path_buf(),
                conn: std::sync::Mutex::new(conn),
            })),
        };
        map.validate(path)?;
        Ok(map)
    }
}

/// The temporary file a save writes before renaming it over `path`.
pub fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "map".into());
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

const CONVENTIONS: &str = "x forward, y right, yaw positive = right turn; keyframe poses \
    T_map_keyframe in the frame of the first session's first scan; edges T_source_target with \
    information over (x, y, yaw); timestamps UNIX us";

const SCHEMA: &str = "
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE sessions (
    id INTEGER PRIMARY KEY, name TEXT NOT NULL, source TEXT NOT NULL, scans INTEGER NOT NULL,
    first_radar_timestamp INTEGER NOT NULL, last_radar_timestamp INTEGER NOT NULL,
    surveyed INTEGER NOT NULL);
CREATE TABLE keyframes (
    id INTEGER PRIMARY KEY, session INTEGER NOT NULL REFERENCES sessions(id),
    radar_timestamp INTEGER NOT NULL, timestamp INTEGER NOT NULL,
    x REAL NOT NULL, y REAL NOT NULL, yaw REAL NOT NULL,
    embedding BLOB NOT NULL, scan_png BLOB NOT NULL, range_resolution_m REAL NOT NULL,
    vx REAL NOT NULL, vy REAL NOT NULL, omega REAL NOT NULL);
CREATE TABLE edges (
    id INTEGER PRIMARY KEY, kind TEXT NOT NULL,
    source INTEGER NOT NULL REFERENCES keyframes(id),
    target INTEGER NOT NULL REFERENCES keyframes(id),
    x REAL NOT NULL, y REAL NOT NULL, yaw REAL NOT NULL,
    info_xx REAL NOT NULL, info_xy REAL NOT NULL, info_xyaw REAL NOT NULL,
    info_yy REAL NOT NULL, info_yyaw REAL NOT NULL, info_yawyaw REAL NOT NULL);
CREATE INDEX keyframes_session ON keyframes(session);
";
