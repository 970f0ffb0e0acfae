//! A map of N keyframes for the scale figures (issue 16: place lookup at 100k keyframes):
//! the keyframes of a real map followed by distractor copies of them until there are N.
//! Each copy is a session of its own 20 km further east, its keyframes' embeddings
//! permuted (so they look like other places to the place index, not like the originals)
//! and their compact scans copied from the source file as they are.
//!
//! `cargo run --release -p radar-map --example scale_map -- <map> <out map> <keyframes>`,
//! then `radar-slam map info <out map>` and `radar-slam map localise <dataset> --map <out
//! map> -o <dir>` give the load time, memory and time per scan at that size.

use radar_io::Pose2;
use radar_map::{Keyframe, Map, MapEdge, Session};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 4 {
        eprintln!("usage: scale_map <map> <out map> <keyframes>");
        std::process::exit(2);
    }
    let map = Map::load(args[1].as_ref()).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1)
    });
    let target: usize = args[3].parse().expect("keyframes: a number");
    let n = map.keyframes.len();
    let mut big = map.clone();
    let mut copy = 0u64;
    while big.keyframes.len() < target {
        copy += 1;
        let sid = big.sessions.len() as u32;
        let first = big.keyframes.len() as u32;
        big.sessions.push(Session {
            id: sid,
            name: format!("distractor {copy}"),
            ..map.sessions[0].clone()
        });
        let shift = Pose2::new(nalgebra::Vector2::new(20_000.0 * copy as f64, 0.0), 0.0);
        let permutation = permutation(map.keyframes[0].embedding.len(), copy);
        for k in map.keyframes.iter().take(target - big.keyframes.len()) {
            big.keyframes.push(Keyframe {
                id: first + k.id,
                session: sid,
                pose: shift * k.pose,
                embedding: permutation.iter().map(|&i| k.embedding[i]).collect(),
                ..k.clone()
            });
        }
        let last = big.keyframes.len() as u32;
        for e in &map.edges {
            let (s, t) = (first + e.source, first + e.target);
            if s < last && t < last {
                big.edges.push(MapEdge {
                    source: s,
                    target: t,
                    ..e.clone()
                });
            }
        }
    }
    let started = std::time::Instant::now();
    big.save(args[2].as_ref()).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1)
    });
    println!(
        "wrote {}: {} keyframes ({n} real, {copy} distractor sessions) in {:.1} s",
        args[2],
        big.keyframes.len(),
        started.elapsed().as_secs_f64()
    );
}

/// A deterministic permutation of `0..len` for copy `seed` (Fisher-Yates on an LCG).
fn permutation(len: usize, seed: u64) -> Vec<usize> {
    let mut p: Vec<usize> = (0..len).collect();
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    for i in (1..len).rev() {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let j = (state >> 33) as usize % (i + 1);
        p.swap(i, j);
    }
    p
}
