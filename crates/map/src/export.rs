//! `map export`: the keyframe poses as CSV and a picture of the map.

use std::path::Path;

use image::{Rgb, RgbImage};
use radar_io::cartesian::{CartesianConfig, CartesianGrid};

use crate::error::{MapError, Result};
use crate::store::Map;

/// Writes `keyframes.csv`: `keyframe,session,radar_timestamp,x,y,yaw` (map frame, metres,
/// radians), one row per keyframe in id order.
pub fn write_keyframes_csv(map: &Map, path: &Path) -> Result<()> {
    let mut text = String::from("keyframe,session,radar_timestamp,x,y,yaw\n");
    for k in &map.keyframes {
        let v = k.pose.translation.vector;
        text.push_str(&format!(
            "{},{},{},{:.6},{:.6},{:.9}\n",
            k.id,
            k.session,
            k.radar_timestamp,
            v.x,
            v.y,
            k.pose.rotation.angle()
        ));
    }
    std::fs::write(path, text).map_err(|e| MapError::io(path, e))
}

/// Colours of the sessions' trajectories (cycled).
const SESSION_COLOURS: [[u8; 3]; 6] = [
    [255, 80, 60],
    [60, 170, 255],
    [90, 220, 90],
    [255, 200, 40],
    [220, 90, 255],
    [40, 230, 220],
];

/// Renders the map: every keyframe's scan accumulated in the map frame (grey, brightest
/// return per pixel), each session's keyframe trajectory in its colour. Map x points up,
/// y right (as the Cartesian scan images). `resolution_m` is metres per pixel (made coarser
/// when the image would exceed 4000 pixels a side). Returns the image.
pub fn render_map(map: &Map, resolution_m: f64) -> Result<RgbImage> {
    if map.keyframes.is_empty() {
        return Err(MapError::Invalid("the map has no keyframes to draw".into()));
    }
    let half = map.place_recognition.resolution_m * map.place_recognition.width_px as f64 / 2.0;
    let s = map.summary(None)?;
    let [x0, y0, x1, y1] = s.extent_m;
    let (x0, y0, x1, y1) = (x0 - half, y0 - half, x1 + half, y1 + half);
    let res = resolution_m.max((x1 - x0).max(y1 - y0) / 4000.0);
    let (h, w) = (
        ((x1 - x0) / res).ceil() as u32 + 1,
        ((y1 - y0) / res).ceil() as u32 + 1,
    );
    let mut acc = vec![0f32; (h * w) as usize];
    let to_px = |x: f64, y: f64| -> Option<(u32, u32)> {
        let (r, c) = ((x1 - x) / res, (y - y0) / res);
        (r >= 0.0 && c >= 0.0 && (r as u32) < h && (c as u32) < w).then_some((r as u32, c as u32))
    };
    let config = CartesianConfig {
        resolution_m: map.place_recognition.resolution_m,
        width_px: map.place_recognition.width_px,
        interpolate_crossover: true,
        slant_height_m: map.place_recognition.slant_height_m,
    };
    let mut grid: Option<CartesianGrid> = None;
    for k in &map.keyframes {
        let scan = map.scan(k.id)?;
        if !grid.as_ref().is_some_and(|g| g.fits(&scan)) {
            grid = Some(CartesianGrid::for_scan(config, &scan)?);
        }
        let g = grid.as_ref().expect("grid just built");
        let img = g.convert(&scan);
        for ((i, j), &v) in img.indexed_iter() {
            if v <= 0.2 {
                continue;
            }
            let (x, y) = g.pixel_to_xy(i as f64, j as f64);
            let p = k.pose * nalgebra::Point2::new(x, y);
            if let Some((r, c)) = to_px(p.x, p.y) {
                let a = &mut acc[(r * w + c) as usize];
                *a = a.max(v);
            }
        }
    }
    let mut out = RgbImage::new(w, h);
    for (n, px) in out.pixels_mut().enumerate() {
        let v = (acc[n] * 255.0).clamp(0.0, 255.0) as u8;
        *px = Rgb([v, v, v]);
    }
    for session in &map.sessions {
        let colour = Rgb(SESSION_COLOURS[session.id as usize % SESSION_COLOURS.len()]);
        let pts: Vec<(f64, f64)> = map
            .keyframes
            .iter()
            .filter(|k| k.session == session.id)
            .map(|k| (k.pose.translation.vector.x, k.pose.translation.vector.y))
            .collect();
        for wnd in pts.windows(2) {
            let (a, b) = (wnd[0], wnd[1]);
            let steps = (((b.0 - a.0).hypot(b.1 - a.1)) / (0.5 * res))
                .ceil()
                .max(1.0) as usize;
            for t in 0..=steps {
                let u = t as f64 / steps as f64;
                let (x, y) = (a.0 + u * (b.0 - a.0), a.1 + u * (b.1 - a.1));
                for (dx, dy) in [(0.0, 0.0), (res, 0.0), (0.0, res)] {
                    if let Some((r, c)) = to_px(x + dx, y + dy) {
                        out.put_pixel(c, r, colour);
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Writes `keyframes.csv` and `map.png` (see [`render_map`], 0.5 m per pixel) into `dir`
/// (created).
pub fn export(map: &Map, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| MapError::io(dir, e))?;
    write_keyframes_csv(map, &dir.join("keyframes.csv"))?;
    let img = render_map(map, 0.5)?;
    let path = dir.join("map.png");
    img.save(&path).map_err(|e| MapError::Image {
        path: path.clone(),
        reason: e.to_string(),
    })
}
