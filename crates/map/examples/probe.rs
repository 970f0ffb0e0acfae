//! Prints, for a few scans of a dataset, the map keyframes place recognition proposes and
//! what registering against each gives (map-frame pose, inliers, distance to ground truth
//! when both datasets are simulated traversals of one world):
//! `cargo run -p radar-map --example probe -- <map> <dataset> <mapping dataset> [scan...]`.

use std::path::Path;

use radar_keypoints::loop_closure::LoopCloser;
use radar_map::Map;
use radar_pose_graph::PlaceIndex;
use radar_slam::{KeypointPlaces, PlaceRecognition};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let map = Map::load(Path::new(&args[1])).unwrap();
    let data = radar_io::dataset::Dataset::open(&args[2]).unwrap();
    let gt = radar_sim::read_world_poses(&Path::new(&args[2]).join("gt/world_poses.csv")).unwrap();
    let gt_map =
        radar_sim::read_world_poses(&Path::new(&args[3]).join("gt/world_poses.csv")).unwrap();
    let t_world_map = gt_map[0].pose;
    let mut places = KeypointPlaces::new(&map.place_recognition).unwrap();
    let mut closer = LoopCloser::new(map.place_recognition.closer_config()).unwrap();
    let mut index = PlaceIndex::new(map.keyframes[0].embedding.len());
    for k in &map.keyframes {
        index.add(&k.embedding);
    }
    for s in args[4..].iter().map(|s| s.parse::<usize>().unwrap()) {
        let scan = data.read_scan(s).unwrap();
        let d = places.describe(&scan, [0.0; 3]).unwrap();
        let truth = t_world_map.inverse() * gt[s].pose;
        let q = closer.frame(&d.place.scan).unwrap();
        println!(
            "scan {s}: truth in map {:.1} {:.1} {:.1} deg",
            truth.translation.vector.x,
            truth.translation.vector.y,
            truth.rotation.angle().to_degrees()
        );
        for (id, sim) in index.query(&d.embedding, 0, 8) {
            let kf = &map.keyframes[id];
            let f = closer.frame(&map.scan(kf.id).unwrap()).unwrap();
            let kd = (kf.pose.translation.vector - truth.translation.vector).norm();
            match closer.register_frames(&f, &q, None) {
                Ok(m) => {
                    let p = kf.pose * m.pose;
                    let e = (p.translation.vector - truth.translation.vector).norm();
                    println!("  kf {id} sim {sim:.3} kf {kd:.1} m away: {} inliers, res {:.2}, err {e:.2} m", m.inliers, m.residual_m);
                }
                Err(e) => println!("  kf {id} sim {sim:.3} kf {kd:.1} m away: {e}"),
            }
        }
    }
}
