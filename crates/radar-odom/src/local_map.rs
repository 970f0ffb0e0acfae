//! Scan-to-local-map matching: each scan is matched against the last few keyframes fused in
//! the newest keyframe's frame instead of against that keyframe alone.
//!
//! Why: a vehicle hides what is behind it, so one keyframe misses the static structure in
//! its shadows, and its own vehicles correlate with the next scans' vehicles. Fused over
//! several keyframes 2-6 m apart, a return fixed in the world lands on the same pixel in
//! each of them, while a vehicle (moving through the world, or alongside at the ego speed)
//! lands somewhere else in each and a shadow covers a different part of the world in each.
//! The simulator separates the two (README "Traffic robustness"): the moving returns make
//! the forward motion underestimated, their shadows leave a yaw bias; on world v1 zeroing the
//! moving returns took a 20-vehicle loop drive from 1.43 % only to 1.20 % (no traffic:
//! 0.30 %), on v2 loops 1313 / 1515 from 5.1 / 6.0 % to 2.1 / 3.6 % (the rest: shadows).
//!
//! Fusion per pixel over the keyframes that see it ([`MapFusion`]): the mean (default: a
//! return seen by one keyframe of three keeps a third of its value, a wall hidden from one
//! keeps two thirds) or the median (a minority return is dropped). The median was measured
//! worse: the 40-strongest-bins mask picks different bins of one surface from different
//! viewpoints, so the median map is sparse and a 20-vehicle drive lost track.
//!
//! Feedback guard: a keyframe joins the map only when its own match passed the keyframe
//! gate; after a failed match the map restarts from the new keyframe alone, so a wrong
//! estimate cannot smear the map for the matches that follow.

use ndarray::Array2;
use radar_io::Pose2;
use serde::{Deserialize, Serialize};

use crate::error::OdomError;

/// Settings of scan-to-local-map matching (TOML section `[local_map]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalMapConfig {
    /// Whether to match against the fused local map (default false: the keyframe alone).
    pub enabled: bool,
    /// Keyframes fused, the newest included (default 3).
    pub keyframes: usize,
    /// How the keyframes are fused per pixel (default `mean`).
    pub fusion: MapFusion,
}

/// Per-pixel fusion of the local map's keyframes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MapFusion {
    /// The mean: a return seen by one keyframe of `n` keeps `1 / n` of its value.
    #[default]
    Mean,
    /// The median of the keyframes that see the pixel: a return seen by a minority is
    /// dropped (measured worse, see the module docs).
    Median,
}

impl Default for LocalMapConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            keyframes: 3,
            fusion: MapFusion::Mean,
        }
    }
}

impl LocalMapConfig {
    /// Checks every field; the error names the one that is wrong.
    pub fn validate(&self) -> Result<(), OdomError> {
        if !(1..=8).contains(&self.keyframes) {
            return Err(OdomError::Config(format!(
                "local_map.keyframes = {} must be within 1..=8",
                self.keyframes
            )));
        }
        Ok(())
    }
}

/// A keyframe of the map: its image and its pose `T_{newest,j}` in the newest keyframe.
struct MapKeyframe {
    image: Array2<f32>,
    in_newest: Pose2,
}

/// The local map: the last keyframes and their fusion.
pub(crate) struct LocalMap {
    config: LocalMapConfig,
    resolution_m: f64,
    keyframes: Vec<MapKeyframe>,
}

impl LocalMap {
    pub(crate) fn new(config: LocalMapConfig, resolution_m: f64) -> Self {
        Self {
            config,
            resolution_m,
            keyframes: Vec::new(),
        }
    }

    /// Forgets every keyframe.
    pub(crate) fn clear(&mut self) {
        self.keyframes.clear();
    }

    /// Adds the new keyframe `image`, `T_{previous keyframe, new}` = `from_previous`
    /// (`None`: the map restarts with this keyframe alone, e.g. after a failed match).
    pub(crate) fn push(&mut self, image: &Array2<f32>, from_previous: Option<&Pose2>) {
        match from_previous {
            None => self.keyframes.clear(),
            Some(t) => {
                let back = t.inverse();
                for k in &mut self.keyframes {
                    k.in_newest = back * k.in_newest;
                }
            }
        }
        self.keyframes.insert(
            0,
            MapKeyframe {
                image: image.clone(),
                in_newest: Pose2::identity(),
            },
        );
        self.keyframes.truncate(self.config.keyframes);
    }

    /// The fused map in the newest keyframe's frame, written into `out` (same size as the
    /// images): per pixel the mean or median of the keyframes whose view holds it (bilinear
    /// samples), the newest keyframe alone where no other sees it.
    pub(crate) fn fuse_into(&self, out: &mut Array2<f32>) {
        let Some(newest) = self.keyframes.first() else {
            return;
        };
        let (w, _) = newest.image.dim();
        if self.keyframes.len() == 1 {
            out.assign(&newest.image);
            return;
        }
        let c = (w / 2) as f64;
        let res = self.resolution_m;
        let r2 = c * c;
        // for each older keyframe: the newest frame's pixel centres in its frame are
        // an affine function of (i, j)
        let maps: Vec<(&Array2<f32>, [f64; 6])> = self.keyframes[1..]
            .iter()
            .map(|k| {
                // q = T_{j,new} p, p = ((c - i) res, (j - c) res); pixel of q: (c - qx/res, c + qy/res)
                let t = k.in_newest.inverse();
                let (s, co) = t.rotation.angle().sin_cos();
                let (tx, ty) = (t.translation.x / res, t.translation.y / res);
                // qx/res = co (c - i) - s (j - c) + tx ; qy/res = s (c - i) + co (j - c) + ty
                // ii = c - qx/res, jj = c + qy/res
                (&k.image, [co, s, tx, s, co, ty])
            })
            .collect();
        let mut samples = Vec::with_capacity(self.keyframes.len());
        for i in 0..w {
            for j in 0..w {
                let (a, b) = (c - i as f64, j as f64 - c);
                samples.clear();
                samples.push(newest.image[(i, j)]);
                for (img, m) in &maps {
                    let qx = m[0] * a - m[1] * b + m[2];
                    let qy = m[3] * a + m[4] * b + m[5];
                    if qx * qx + qy * qy > r2 {
                        continue; // outside that keyframe's view
                    }
                    if let Some(v) = bilinear(img, c - qx, c + qy) {
                        samples.push(v);
                    }
                }
                out[(i, j)] = match self.config.fusion {
                    MapFusion::Median => median(&mut samples),
                    MapFusion::Mean => samples.iter().sum::<f32>() / samples.len() as f32,
                };
            }
        }
    }
}

/// Bilinear sample of `image` at fractional pixel `(i, j)`; `None` outside.
fn bilinear(image: &Array2<f32>, i: f64, j: f64) -> Option<f32> {
    let (h, w) = image.dim();
    if !(i >= 0.0 && j >= 0.0 && i <= (h - 1) as f64 && j <= (w - 1) as f64) {
        return None;
    }
    let (i0, j0) = (i.floor() as usize, j.floor() as usize);
    let (i1, j1) = ((i0 + 1).min(h - 1), (j0 + 1).min(w - 1));
    let (fi, fj) = ((i - i0 as f64) as f32, (j - j0 as f64) as f32);
    let top = image[(i0, j0)] * (1.0 - fj) + image[(i0, j1)] * fj;
    let bottom = image[(i1, j0)] * (1.0 - fj) + image[(i1, j1)] * fj;
    Some(top * (1.0 - fi) + bottom * fi)
}

/// Median of a few values (the mean of the middle two for an even count).
fn median(v: &mut [f32]) -> f32 {
    v.sort_by(f32::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// 81 x 81 px at 0.5 m/px, sensor at world x = `sx`: a wall at world y = 8 and a blob
    /// (a vehicle) at sensor-frame (5, -6), i.e. moving with the sensor.
    fn scene(sx: f64, blob: bool) -> Array2<f32> {
        let (w, res) = (81usize, 0.5);
        let c = (w / 2) as f64;
        let mut image = Array2::zeros((w, w));
        for k in -80..=80 {
            let x = k as f64 * 0.5 - sx;
            let i = (c - x / res).round();
            if (0.0..w as f64).contains(&i) {
                image[(i as usize, (c + 8.0 / res) as usize)] = 1.0;
            }
        }
        if blob {
            for di in 0..4 {
                for dj in 0..3 {
                    image[((c - 5.0 / res) as usize + di, (c - 6.0 / res) as usize + dj)] = 1.0;
                }
            }
        }
        image
    }

    #[test]
    fn the_map_drops_or_dilutes_a_moving_blob_and_keeps_a_wall() {
        let mut map = LocalMap::new(
            LocalMapConfig {
                enabled: true,
                keyframes: 3,
                fusion: MapFusion::Median,
            },
            0.5,
        );
        let step = Pose2::new(Vector2::new(4.0, 0.0), 0.0);
        map.push(&scene(0.0, true), None);
        map.push(&scene(4.0, true), Some(&step));
        map.push(&scene(8.0, true), Some(&step));
        let mut out = Array2::zeros((81, 81));
        map.fuse_into(&mut out);
        let c = 40usize;
        // the blob of the newest keyframe is outvoted by the two older ones
        let blob: f32 = (0..4)
            .flat_map(|di| (0..3).map(move |dj| (c - 10 + di, c - 12 + dj)))
            .map(|p| out[p])
            .sum();
        assert!(blob < 1e-6, "blob {blob}");
        // the wall column is intact where the older keyframes see it
        let wall: f32 = (20..60).map(|i| out[(i, c + 16)]).sum();
        assert!(wall > 39.0, "wall {wall}");
        // a wall hidden from one keyframe (occluded) is still kept by the median
        let mut hidden = scene(8.0, false);
        hidden.column_mut(c + 16).fill(0.0);
        map.clear();
        map.push(&scene(0.0, false), None);
        map.push(&scene(4.0, false), Some(&step));
        map.push(&hidden, Some(&step));
        map.fuse_into(&mut out);
        let wall: f32 = (20..60).map(|i| out[(i, c + 16)]).sum();
        assert!(wall > 39.0, "occluded wall {wall}");
        // the mean keeps a third of a one-keyframe blob and two thirds of a hidden wall
        map.config.fusion = MapFusion::Mean;
        map.clear();
        map.push(&scene(0.0, false), None);
        map.push(&scene(4.0, false), Some(&step));
        map.push(&scene(8.0, true), Some(&step));
        map.fuse_into(&mut out);
        let blob = out[(c - 10, c - 12)];
        assert!((blob - 1.0 / 3.0).abs() < 1e-6, "mean blob {blob}");
    }
}
