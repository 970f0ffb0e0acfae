//! Draws the simulated world (surfaces grey, point reflectors white, route path dark grey,
//! the sensor at time t as a cross) as a top-view PNG, for checking world generation.
//!
//! `cargo run --release -p radar-sim --example world_map -- <out.png> [seed] [t_seconds] [metres_per_px]`

use radar_sim::{Shape, SimConfig, Simulator};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = args
        .get(1)
        .cloned()
        .unwrap_or_else(|| "/tmp/world.png".into());
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let t: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(30.0);
    let mpp: f64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(0.5);
    let sim = Simulator::new(SimConfig::quick(t + 2.0, seed, 0.0))?;
    let (lo, hi) = sim.route().bounds();
    let y0 = lo[1] - 60.0;
    let w = ((hi[1] - lo[1] + 120.0) / mpp) as usize; // image x = world y (right)
    let h = ((hi[0] - lo[0] + 120.0) / mpp) as usize; // image y = -world x (forward up)
    let mut img = vec![0u8; w * h];
    let mut put = |x: f64, y: f64, v: u8| {
        let (c, r) = ((y - y0) / mpp, (hi[0] + 60.0 - x) / mpp);
        if c >= 0.0 && r >= 0.0 && (c as usize) < w && (r as usize) < h {
            let p = &mut img[r as usize * w + c as usize];
            *p = (*p).max(v);
        }
    };
    for (p, _) in sim.route().path.resample(0.5) {
        put(p[0], p[1], 60);
    }
    for s in sim.world().surfaces() {
        match s.shape {
            Shape::Segment { a, b } => {
                let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / (0.5 * mpp)).ceil() as usize + 1;
                for k in 0..=n {
                    let u = k as f64 / n as f64;
                    put(a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]), 170);
                }
            }
            Shape::Circle { centre, .. } => put(centre[0], centre[1], 110),
        }
    }
    for p in sim.world().points() {
        put(p.position[0], p.position[1], 255);
    }
    let e = sim.route().state_at(t);
    for d in -8..=8 {
        put(e[0] + d as f64 * mpp, e[1], 255);
        put(e[0], e[1] + d as f64 * mpp, 255);
    }
    let file = std::fs::File::create(&out)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&img)?;
    eprintln!(
        "{out}: {w}x{h}, sensor at ({:.1}, {:.1}) heading {:.2} rad",
        e[0], e[1], e[2]
    );
    Ok(())
}
