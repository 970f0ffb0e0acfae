//! `run.mcap`: the run for Foxglove, JSON-encoded messages with Foxglove's well-known schemas
//! (foxglove.CompressedImage, PoseInFrame, PosesInFrame, SceneUpdate, PointCloud), so the
//! file opens without any setup.
//!
//! Frames: poses, trajectory, loop-closure lines and keypoints are in frame `map` (the first
//! scan's frame) in Foxglove's convention, x forward, y LEFT, z up: our sensor-frame (x, y,
//! yaw) (y right, z down) is written as (x, -y, -yaw). The scan image is in frame `radar`,
//! forward up, as the Cartesian grid of DESIGN.md section 2.
//!
//! Writing runs on its own thread (PNG encoding, JSON, zstd chunks) behind a bounded queue.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::thread::JoinHandle;

use anyhow::Context as _;
use crossbeam_channel::Sender;
use radar_io::Pose2;
use serde_json::{json, Value};

/// Topic of the Cartesian scan images (foxglove.CompressedImage, PNG).
pub const TOPIC_IMAGE: &str = "/radar/image";
/// Topic of the current optimised pose (foxglove.PoseInFrame).
pub const TOPIC_POSE: &str = "/slam/pose";
/// Topic of the dead-reckoned odometry pose (foxglove.PoseInFrame).
pub const TOPIC_ODOMETRY: &str = "/slam/odometry_pose";
/// Topic of the growing optimised trajectory (foxglove.PosesInFrame, keyframes only).
pub const TOPIC_TRAJECTORY: &str = "/slam/trajectory";
/// Topic of the loop-closure lines (foxglove.SceneUpdate with line primitives).
pub const TOPIC_LOOPS: &str = "/slam/loop_closures";
/// Topic of the scan's keypoints in the map frame (foxglove.PointCloud).
pub const TOPIC_KEYPOINTS: &str = "/radar/keypoints";
/// Topic of each odometry estimate's health (radar_slam.OdometryHealth: `verdict` ok /
/// doubtful / failed and `reason`, as the `health` columns of `odometry.csv`).
pub const TOPIC_HEALTH: &str = "/slam/odometry_health";

/// One record for the writer thread.
pub enum Record {
    /// Per-scan messages.
    Scan {
        /// Scan mid-time, UNIX us.
        time_us: i64,
        /// Cartesian image (row-major, forward up), 8-bit, when this scan gets one.
        image: Option<(Vec<u8>, usize, usize)>,
        /// Current optimised pose `T_map_k`.
        pose: Pose2,
        /// Dead-reckoned pose `T_0_k`.
        odometry_pose: Pose2,
        /// Keypoints already in the map frame (our convention), metres.
        keypoints: Vec<[f64; 2]>,
        /// The odometry estimate's health, when the odometry judges it.
        health: Option<radar_odom::FrameHealth>,
    },
    /// The trajectory (keyframe poses, map frame).
    Trajectory {
        /// Time of the message, UNIX us.
        time_us: i64,
        /// Poses `T_map_k`.
        poses: Vec<Pose2>,
    },
    /// All loop closures so far, as segments between the two keyframe positions.
    Loops {
        /// Time of the message, UNIX us.
        time_us: i64,
        /// Segment end points (map frame, our convention), metres.
        segments: Vec<([f64; 2], [f64; 2])>,
    },
}

/// Message counts per topic, as written.
pub type Counts = BTreeMap<String, u64>;

/// The MCAP writer thread.
pub struct McapSink {
    tx: Option<Sender<Record>>,
    thread: Option<JoinHandle<anyhow::Result<Counts>>>,
}

impl McapSink {
    /// Creates `path` and starts the writer thread.
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let file = File::create(path).with_context(|| format!("{}", path.display()))?;
        let writer = Writer::new(BufWriter::new(file))
            .with_context(|| format!("{}: cannot start MCAP", path.display()))?;
        let (tx, rx) = crossbeam_channel::bounded::<Record>(32);
        let shown = path.display().to_string();
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                let mut writer = writer;
                for record in rx {
                    writer.write(record).with_context(|| shown.clone())?;
                }
                writer.finish().with_context(|| shown.clone())
            })?;
        Ok(McapSink {
            tx: Some(tx),
            thread: Some(thread),
        })
    }

    /// Queues a record (waits if the writer is 32 records behind).
    pub fn send(&self, record: Record) -> anyhow::Result<()> {
        if let Some(tx) = &self.tx {
            if tx.send(record).is_err() {
                anyhow::bail!("the MCAP writer stopped");
            }
        }
        Ok(())
    }

    /// Writes everything queued, the summary and the footer; returns the message counts.
    pub fn finish(mut self) -> anyhow::Result<Counts> {
        self.tx = None;
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| anyhow::anyhow!("the MCAP writer panicked"))?,
            None => Ok(Counts::new()),
        }
    }
}

impl Drop for McapSink {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct Channels {
    image: u16,
    pose: u16,
    odometry: u16,
    trajectory: u16,
    loops: u16,
    keypoints: u16,
    health: u16,
}

struct Writer {
    mcap: mcap::Writer<BufWriter<File>>,
    channels: Channels,
    sequence: u32,
    names: BTreeMap<u16, &'static str>,
}

impl Writer {
    fn new(w: BufWriter<File>) -> anyhow::Result<Self> {
        let mut mcap = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("radar-slam ", env!("CARGO_PKG_VERSION")))
            .create(w)?;
        let mut schema = |name: &str, body: Value| -> anyhow::Result<u16> {
            Ok(mcap.add_schema(name, "jsonschema", body.to_string().as_bytes())?)
        };
        let image_s = schema("foxglove.CompressedImage", schemas::compressed_image())?;
        let pose_s = schema("foxglove.PoseInFrame", schemas::pose_in_frame())?;
        let poses_s = schema("foxglove.PosesInFrame", schemas::poses_in_frame())?;
        let scene_s = schema("foxglove.SceneUpdate", schemas::scene_update())?;
        let cloud_s = schema("foxglove.PointCloud", schemas::point_cloud())?;
        let health_s = schema("radar_slam.OdometryHealth", schemas::odometry_health())?;
        let meta = BTreeMap::new();
        let mut channel = |schema: u16, topic: &str| -> anyhow::Result<u16> {
            Ok(mcap.add_channel(schema, topic, "json", &meta)?)
        };
        let channels = Channels {
            image: channel(image_s, TOPIC_IMAGE)?,
            pose: channel(pose_s, TOPIC_POSE)?,
            odometry: channel(pose_s, TOPIC_ODOMETRY)?,
            trajectory: channel(poses_s, TOPIC_TRAJECTORY)?,
            loops: channel(scene_s, TOPIC_LOOPS)?,
            keypoints: channel(cloud_s, TOPIC_KEYPOINTS)?,
            health: channel(health_s, TOPIC_HEALTH)?,
        };
        let names = BTreeMap::from([
            (channels.image, TOPIC_IMAGE),
            (channels.pose, TOPIC_POSE),
            (channels.odometry, TOPIC_ODOMETRY),
            (channels.trajectory, TOPIC_TRAJECTORY),
            (channels.loops, TOPIC_LOOPS),
            (channels.keypoints, TOPIC_KEYPOINTS),
            (channels.health, TOPIC_HEALTH),
        ]);
        Ok(Writer {
            mcap,
            channels,
            sequence: 0,
            names,
        })
    }

    fn put(&mut self, channel: u16, time_us: i64, message: &Value) -> anyhow::Result<()> {
        let t = (time_us.max(0) as u64) * 1000;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: t,
            publish_time: t,
        };
        self.mcap
            .write_to_known_channel(&header, message.to_string().as_bytes())?;
        Ok(())
    }

    fn write(&mut self, record: Record) -> anyhow::Result<()> {
        match record {
            Record::Scan {
                time_us,
                image,
                pose,
                odometry_pose,
                keypoints,
                health,
            } => {
                let stamp = stamp(time_us);
                let health_stamp = stamp.clone();
                if let Some((pixels, w, h)) = image {
                    let png = encode_png(&pixels, w, h)?;
                    let m = json!({
                        "timestamp": stamp, "frame_id": "radar",
                        "data": base64(&png), "format": "png"
                    });
                    self.put(self.channels.image, time_us, &m)?;
                }
                let m = json!({"timestamp": stamp, "frame_id": "map", "pose": pose_json(&pose)});
                self.put(self.channels.pose, time_us, &m)?;
                let m = json!({"timestamp": stamp, "frame_id": "map",
                    "pose": pose_json(&odometry_pose)});
                self.put(self.channels.odometry, time_us, &m)?;
                let mut data = Vec::with_capacity(keypoints.len() * 12);
                for p in &keypoints {
                    for v in [p[0] as f32, -p[1] as f32, 0.0f32] {
                        data.extend_from_slice(&v.to_le_bytes());
                    }
                }
                let m = json!({
                    "timestamp": stamp, "frame_id": "map",
                    "pose": pose_json(&Pose2::identity()),
                    "point_stride": 12,
                    "fields": [
                        {"name": "x", "offset": 0, "type": 7},
                        {"name": "y", "offset": 4, "type": 7},
                        {"name": "z", "offset": 8, "type": 7}
                    ],
                    "data": base64(&data)
                });
                self.put(self.channels.keypoints, time_us, &m)?;
                if let Some(h) = health {
                    let m = json!({"timestamp": health_stamp, "verdict": h.verdict.as_str(),
                        "reason": h.reason.as_str()});
                    self.put(self.channels.health, time_us, &m)?;
                }
            }
            Record::Trajectory { time_us, poses } => {
                let m = json!({
                    "timestamp": stamp(time_us), "frame_id": "map",
                    "poses": poses.iter().map(pose_json).collect::<Vec<_>>()
                });
                self.put(self.channels.trajectory, time_us, &m)?;
            }
            Record::Loops { time_us, segments } => {
                let points: Vec<Value> = segments
                    .iter()
                    .flat_map(|(a, b)| [point_json(a), point_json(b)])
                    .collect();
                let m = json!({
                    "deletions": [],
                    "entities": [{
                        "timestamp": stamp(time_us), "frame_id": "map", "id": "loop_closures",
                        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false,
                        "metadata": [], "arrows": [], "cubes": [], "spheres": [],
                        "cylinders": [], "triangles": [], "texts": [], "models": [],
                        "lines": [{
                            "type": 2, "pose": pose_json(&Pose2::identity()),
                            "thickness": 3.0, "scale_invariant": true,
                            "points": points,
                            "color": {"r": 1.0, "g": 0.2, "b": 0.2, "a": 1.0},
                            "colors": [], "indices": []
                        }]
                    }]
                });
                self.put(self.channels.loops, time_us, &m)?;
            }
        }
        Ok(())
    }

    fn finish(mut self) -> anyhow::Result<Counts> {
        let summary = self.mcap.finish()?;
        let mut counts = Counts::new();
        for (id, name) in &self.names {
            let n = summary
                .stats
                .as_ref()
                .and_then(|s| s.channel_message_counts.get(id).copied())
                .unwrap_or(0);
            counts.insert(name.to_string(), n);
        }
        Ok(counts)
    }
}

fn stamp(time_us: i64) -> Value {
    let t = time_us.max(0);
    json!({"sec": t / 1_000_000, "nsec": (t % 1_000_000) * 1000})
}

/// A pose in Foxglove's convention (y left, z up).
fn pose_json(p: &Pose2) -> Value {
    let [x, y, yaw] = radar_io::pose_to_xyyaw(p);
    let (qz, qw) = (-yaw * 0.5).sin_cos();
    json!({"position": {"x": x, "y": -y, "z": 0.0},
           "orientation": {"x": 0.0, "y": 0.0, "z": qz, "w": qw}})
}

fn point_json(p: &[f64; 2]) -> Value {
    json!({"x": p[0], "y": -p[1], "z": 0.0})
}

fn encode_png(pixels: &[u8], w: usize, h: usize) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::with_capacity(pixels.len() / 2);
    {
        let mut enc = png::Encoder::new(&mut out, w as u32, h as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        let mut writer = enc.write_header()?;
        writer.write_image_data(pixels)?;
    }
    Ok(out)
}

/// Standard base64 (RFC 4648, with padding): how Foxglove's JSON encoding carries bytes.
pub fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            if i <= chunk.len() {
                s.push(T[((n >> shift) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// JSON schemas of the Foxglove message types used (the fields we write).
mod schemas {
    use serde_json::{json, Value};

    fn time() -> Value {
        json!({"type": "object", "properties": {
            "sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}}})
    }
    fn vector3() -> Value {
        json!({"type": "object", "properties": {
            "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}})
    }
    fn pose() -> Value {
        json!({"type": "object", "properties": {
            "position": vector3(),
            "orientation": {"type": "object", "properties": {
                "x": {"type": "number"}, "y": {"type": "number"},
                "z": {"type": "number"}, "w": {"type": "number"}}}}})
    }
    fn bytes() -> Value {
        json!({"type": "string", "contentEncoding": "base64"})
    }
    pub fn compressed_image() -> Value {
        json!({"title": "foxglove.CompressedImage", "type": "object", "properties": {
            "timestamp": time(), "frame_id": {"type": "string"},
            "data": bytes(), "format": {"type": "string"}}})
    }
    pub fn pose_in_frame() -> Value {
        json!({"title": "foxglove.PoseInFrame", "type": "object", "properties": {
            "timestamp": time(), "frame_id": {"type": "string"}, "pose": pose()}})
    }
    pub fn poses_in_frame() -> Value {
        json!({"title": "foxglove.PosesInFrame", "type": "object", "properties": {
            "timestamp": time(), "frame_id": {"type": "string"},
            "poses": {"type": "array", "items": pose()}}})
    }
    pub fn scene_update() -> Value {
        let color = json!({"type": "object", "properties": {
            "r": {"type": "number"}, "g": {"type": "number"},
            "b": {"type": "number"}, "a": {"type": "number"}}});
        let line = json!({"type": "object", "properties": {
            "type": {"type": "integer"}, "pose": pose(), "thickness": {"type": "number"},
            "scale_invariant": {"type": "boolean"},
            "points": {"type": "array", "items": vector3()},
            "color": color, "colors": {"type": "array", "items": color},
            "indices": {"type": "array", "items": {"type": "integer"}}}});
        let any = json!({"type": "array", "items": {"type": "object"}});
        json!({"title": "foxglove.SceneUpdate", "type": "object", "properties": {
            "deletions": any,
            "entities": {"type": "array", "items": {"type": "object", "properties": {
                "timestamp": time(), "frame_id": {"type": "string"}, "id": {"type": "string"},
                "lifetime": time(), "frame_locked": {"type": "boolean"},
                "metadata": any, "arrows": any, "cubes": any, "spheres": any,
                "cylinders": any, "triangles": any, "texts": any, "models": any,
                "lines": {"type": "array", "items": line}}}}}})
    }
    pub fn odometry_health() -> Value {
        json!({"title": "radar_slam.OdometryHealth", "type": "object", "properties": {
            "timestamp": time(),
            "verdict": {"type": "string", "enum": ["ok", "doubtful", "failed"]},
            "reason": {"type": "string"}}})
    }
    pub fn point_cloud() -> Value {
        json!({"title": "foxglove.PointCloud", "type": "object", "properties": {
            "timestamp": time(), "frame_id": {"type": "string"}, "pose": pose(),
            "point_stride": {"type": "integer", "minimum": 0},
            "fields": {"type": "array", "items": {"type": "object", "properties": {
                "name": {"type": "string"}, "offset": {"type": "integer"},
                "type": {"type": "integer"}}}},
            "data": bytes()}})
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (input, out) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(input.as_bytes()), out);
        }
    }

    #[test]
    fn writes_an_mcap_with_every_channel() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let sink = McapSink::create(&path).unwrap();
        for i in 0..3 {
            sink.send(Record::Scan {
                time_us: 1_000_000 + i * 250_000,
                image: (i == 0).then(|| (vec![7u8; 16], 4, 4)),
                pose: Pose2::identity(),
                odometry_pose: Pose2::identity(),
                keypoints: vec![[1.0, 2.0]],
                health: Some(radar_odom::FrameHealth::OK),
            })
            .unwrap();
        }
        sink.send(Record::Trajectory {
            time_us: 2_000_000,
            poses: vec![Pose2::identity(); 2],
        })
        .unwrap();
        sink.send(Record::Loops {
            time_us: 2_000_000,
            segments: vec![([0.0, 0.0], [1.0, 1.0])],
        })
        .unwrap();
        let counts = sink.finish().unwrap();
        assert_eq!(counts[TOPIC_IMAGE], 1);
        assert_eq!(counts[TOPIC_POSE], 3);
        assert_eq!(counts[TOPIC_KEYPOINTS], 3);
        assert_eq!(counts[TOPIC_TRAJECTORY], 1);
        assert_eq!(counts[TOPIC_LOOPS], 1);
        assert_eq!(counts[TOPIC_HEALTH], 3);
        let bytes = std::fs::read(&path).unwrap();
        let messages: Vec<_> = mcap::MessageStream::new(&bytes).unwrap().collect();
        // 3 scans x (pose, odometry pose, keypoints, health) + 1 image + trajectory + loops
        assert_eq!(messages.len(), 3 * 4 + 1 + 2);
        let first = messages[0].as_ref().unwrap();
        assert_eq!(
            first.channel.schema.as_ref().unwrap().name,
            "foxglove.CompressedImage"
        );
        let v: Value = serde_json::from_slice(&first.data).unwrap();
        assert_eq!(v["format"], "png");
    }
}
