//! Model metadata (`metadata_props`, DESIGN.md section 5) and the caller's expectations.
//!
//! Keys: `radar_slam.kind` (`mask` | `keypoints`), `resolution_m`, `width_px`,
//! `representation` (`cartesian` | `polar`), `cell_px` and `descriptor_dim` (keypoint models),
//! `trained_on`, and for mask models `gates` (`raw`, the default, | `classical` with
//! `k_strongest` and optionally `peak_window_bins`: the image the mask multiplies; the input
//! is the power either way). Every key is also accepted with the `radar_slam.` prefix
//! (`radar_slam.width_px`); when both spellings are present they must agree.

use std::fmt;

/// What a model computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// Per-pixel mask in [0, 1] (`scan` -> `mask`).
    Mask,
    /// Keypoint locations, scores and dense descriptors.
    Keypoints,
}

impl ModelKind {
    /// The metadata spelling (`mask`, `keypoints`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Mask => "mask",
            Self::Keypoints => "keypoints",
        }
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The image layout a model works on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Representation {
    /// A square Cartesian grid, `width_px` x `width_px`, `resolution_m` metres per pixel,
    /// sensor at the centre pixel (the radar-io `CartesianGrid` convention).
    Cartesian,
    /// The polar image: one row per azimuth, `width_px` range bins of `resolution_m` metres.
    Polar,
}

impl Representation {
    /// The metadata spelling (`cartesian`, `polar`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Cartesian => "cartesian",
            Self::Polar => "polar",
        }
    }
}

impl fmt::Display for Representation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The image a mask model's output multiplies (`gates`). Its input is the power image
/// either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GatedImage {
    /// The power itself (`power / 255`; `gates` absent or `raw`).
    #[default]
    Raw,
    /// The classical mask's image: per azimuth the `k_strongest` strongest bins (no CFAR),
    /// of those only each return's peak within `peak_window_bins` when that is > 0, the rest
    /// 0 (`gates = classical`): the model only removes returns the hand-made mask kept.
    Classical {
        /// Bins kept per azimuth (`k_strongest`).
        k_strongest: usize,
        /// Peak window along range in bins (`peak_window_bins`, 0 or absent: off).
        peak_window_bins: usize,
    },
}

/// The metadata a radar-slam model carries.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelMetadata {
    /// What the model computes (`radar_slam.kind`).
    pub kind: ModelKind,
    /// Metres per pixel of the model's grid (Cartesian) or per range bin (polar).
    pub resolution_m: f64,
    /// Grid width in pixels (Cartesian: the image is `width_px` x `width_px`) or the number
    /// of range bins (polar).
    pub width_px: usize,
    /// Cartesian or polar input.
    pub representation: Representation,
    /// Keypoint cell size in pixels (one keypoint per `cell_px` x `cell_px` cell); required
    /// by keypoint models (checked when loading one).
    pub cell_px: Option<usize>,
    /// Descriptor length `D`; required by keypoint models (checked when loading one).
    pub descriptor_dim: Option<usize>,
    /// A line saying on what data the model was trained, if the model says.
    pub trained_on: Option<String>,
    /// Mask models: the image the mask multiplies (the power unless the model says).
    pub gates: GatedImage,
}

/// What the caller needs from a model; `None` fields are not checked.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Expectation {
    /// Required grid resolution (m/px); compared with a relative tolerance of 1e-6.
    pub resolution_m: Option<f64>,
    /// Required grid width (pixels).
    pub width_px: Option<usize>,
    /// Required representation.
    pub representation: Option<Representation>,
    /// Required input channels (mask models: 1 single, 2 dual).
    pub channels: Option<usize>,
    /// Required keypoint cell size (pixels).
    pub cell_px: Option<usize>,
    /// Required descriptor length.
    pub descriptor_dim: Option<usize>,
}

/// The metadata key prefix this project uses.
const PREFIX: &str = "radar_slam.";

impl ModelMetadata {
    /// Parses metadata from a key lookup (`lookup("width_px")` returns the stored string).
    ///
    /// # Errors
    /// A message naming the missing or malformed key.
    pub fn parse(lookup: impl Fn(&str) -> Option<String>) -> Result<Self, String> {
        let get = |key: &str| -> Result<Option<String>, String> {
            let bare = key.strip_prefix(PREFIX).unwrap_or(key);
            let prefixed = format!("{PREFIX}{bare}");
            match (lookup(bare), lookup(&prefixed)) {
                (Some(a), Some(b)) if a.trim() != b.trim() => Err(format!(
                    "`{bare}` = {a:?} but `{prefixed}` = {b:?}; they must agree"
                )),
                (a, b) => Ok(a.or(b).map(|v| v.trim().to_string())),
            }
        };
        let required = |key: &str| get(key)?.ok_or_else(|| format!("missing key `{key}`"));
        let kind = match required("radar_slam.kind")?.as_str() {
            "mask" => ModelKind::Mask,
            "keypoints" => ModelKind::Keypoints,
            other => {
                return Err(format!(
                    "`radar_slam.kind` = {other:?}, expected `mask` or `keypoints`"
                ))
            }
        };
        let resolution_m: f64 = parse_number("resolution_m", &required("resolution_m")?)?;
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(format!(
                "`resolution_m` = {resolution_m}, expected a positive number of metres"
            ));
        }
        let width_px = parse_count("width_px", &required("width_px")?)?;
        let representation = match required("representation")?.as_str() {
            "cartesian" => Representation::Cartesian,
            "polar" => Representation::Polar,
            other => {
                return Err(format!(
                    "`representation` = {other:?}, expected `cartesian` or `polar`"
                ))
            }
        };
        let optional_count = |key: &str| -> Result<Option<usize>, String> {
            get(key)?.map(|v| parse_count(key, &v)).transpose()
        };
        let cell_px = optional_count("cell_px")?;
        let descriptor_dim = optional_count("descriptor_dim")?;
        let gates = match get("gates")?.as_deref() {
            None | Some("") | Some("raw") => GatedImage::Raw,
            Some("classical") => GatedImage::Classical {
                k_strongest: optional_count("k_strongest")?
                    .ok_or("`gates` = \"classical\" needs `k_strongest` (bins kept per azimuth)")?,
                peak_window_bins: match get("peak_window_bins")?.as_deref() {
                    None | Some("0") => 0,
                    Some(v) => parse_count("peak_window_bins", v)?,
                },
            },
            Some(other) => {
                return Err(format!(
                    "`gates` = {other:?}, expected `raw` or `classical`"
                ))
            }
        };
        Ok(Self {
            kind,
            resolution_m,
            width_px,
            representation,
            cell_px,
            descriptor_dim,
            trained_on: get("trained_on")?.filter(|s| !s.is_empty()),
            gates,
        })
    }

    /// Every way this metadata (plus the model's input `channels`) differs from `expected`,
    /// one line each (`width_px: model has 251, expected 501`); empty when it fits.
    pub fn differences(&self, channels: usize, expected: &Expectation) -> Vec<String> {
        let mut out = Vec::new();
        let mut differ = |name: &str, model: String, wanted: String| {
            out.push(format!("{name}: model has {model}, expected {wanted}"));
        };
        if let Some(r) = expected.resolution_m {
            if (self.resolution_m - r).abs() > 1e-6 * r.abs().max(1e-12) {
                differ("resolution_m", self.resolution_m.to_string(), r.to_string());
            }
        }
        if let Some(w) = expected.width_px.filter(|&w| w != self.width_px) {
            differ("width_px", self.width_px.to_string(), w.to_string());
        }
        if let Some(r) = expected
            .representation
            .filter(|&r| r != self.representation)
        {
            differ(
                "representation",
                self.representation.to_string(),
                r.to_string(),
            );
        }
        if let Some(c) = expected.channels.filter(|&c| c != channels) {
            differ("channels", channels.to_string(), c.to_string());
        }
        let optional = |v: Option<usize>| v.map_or("none".to_string(), |v| v.to_string());
        if let Some(c) = expected.cell_px.filter(|&c| Some(c) != self.cell_px) {
            differ("cell_px", optional(self.cell_px), c.to_string());
        }
        if let Some(d) = expected
            .descriptor_dim
            .filter(|&d| Some(d) != self.descriptor_dim)
        {
            differ(
                "descriptor_dim",
                optional(self.descriptor_dim),
                d.to_string(),
            );
        }
        out
    }
}

fn parse_number(key: &str, value: &str) -> Result<f64, String> {
    value
        .parse()
        .map_err(|_| format!("`{key}` = {value:?} is not a number"))
}

fn parse_count(key: &str, value: &str) -> Result<usize, String> {
    match value.parse::<usize>() {
        Ok(n) if n > 0 => Ok(n),
        _ => Err(format!("`{key}` = {value:?}, expected a positive integer")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn props<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            pairs
                .iter()
                .find(|(a, _)| *a == k)
                .map(|(_, v)| v.to_string())
        }
    }

    const MASK: &[(&str, &str)] = &[
        ("radar_slam.kind", "mask"),
        ("resolution_m", "0.4"),
        ("width_px", "251"),
        ("representation", "cartesian"),
        ("trained_on", "simulated drives"),
    ];

    #[test]
    fn parses_mask_metadata() {
        let m = ModelMetadata::parse(props(MASK)).unwrap();
        assert_eq!(m.kind, ModelKind::Mask);
        assert_eq!(m.resolution_m, 0.4);
        assert_eq!(m.width_px, 251);
        assert_eq!(m.representation, Representation::Cartesian);
        assert_eq!(m.trained_on.as_deref(), Some("simulated drives"));
        assert_eq!(m.cell_px, None);
        assert_eq!(m.gates, GatedImage::Raw);
    }

    #[test]
    fn a_mask_gating_the_classical_image_needs_its_k() {
        let mut pairs = MASK.to_vec();
        pairs.push(("gates", "classical"));
        let err = ModelMetadata::parse(props(&pairs)).unwrap_err();
        assert!(err.contains("k_strongest"), "{err}");
        pairs.push(("k_strongest", "40"));
        let m = ModelMetadata::parse(props(&pairs)).unwrap();
        assert_eq!(
            m.gates,
            GatedImage::Classical {
                k_strongest: 40,
                peak_window_bins: 0
            }
        );
        pairs.push(("peak_window_bins", "20"));
        let m = ModelMetadata::parse(props(&pairs)).unwrap();
        assert_eq!(
            m.gates,
            GatedImage::Classical {
                k_strongest: 40,
                peak_window_bins: 20
            }
        );
        pairs[5] = ("gates", "cfar");
        let err = ModelMetadata::parse(props(&pairs)).unwrap_err();
        assert!(err.contains("expected `raw` or `classical`"), "{err}");
    }

    #[test]
    fn prefixed_keys_are_accepted_but_must_agree() {
        let mut pairs = MASK.to_vec();
        pairs[2] = ("radar_slam.width_px", "251");
        assert_eq!(ModelMetadata::parse(props(&pairs)).unwrap().width_px, 251);
        pairs.push(("width_px", "250"));
        let err = ModelMetadata::parse(props(&pairs)).unwrap_err();
        assert!(err.contains("must agree"), "{err}");
    }

    #[test]
    fn malformed_values_name_the_key() {
        for (key, value, needle) in [
            ("resolution_m", "fine", "resolution_m"),
            ("resolution_m", "-1", "positive"),
            ("width_px", "0", "width_px"),
            ("representation", "spherical", "representation"),
            ("radar_slam.kind", "segmentation", "radar_slam.kind"),
        ] {
            let pairs: Vec<_> = MASK
                .iter()
                .map(|&(k, v)| if k == key { (k, value) } else { (k, v) })
                .collect();
            let err = ModelMetadata::parse(props(&pairs)).unwrap_err();
            assert!(err.contains(needle), "{key}={value}: {err}");
        }
        let pairs: Vec<_> = MASK
            .iter()
            .copied()
            .filter(|(k, _)| *k != "width_px")
            .collect();
        assert_eq!(
            ModelMetadata::parse(props(&pairs)).unwrap_err(),
            "missing key `width_px`"
        );
    }

    #[test]
    fn keypoint_sizes_are_parsed() {
        let mut pairs = MASK.to_vec();
        pairs[0] = ("radar_slam.kind", "keypoints");
        pairs.push(("cell_px", "8"));
        pairs.push(("descriptor_dim", "32"));
        let m = ModelMetadata::parse(props(&pairs)).unwrap();
        assert_eq!(m.kind, ModelKind::Keypoints);
        assert_eq!((m.cell_px, m.descriptor_dim), (Some(8), Some(32)));
    }

    #[test]
    fn differences_list_each_mismatch() {
        let m = ModelMetadata::parse(props(MASK)).unwrap();
        let same = Expectation {
            resolution_m: Some(0.4000000001),
            width_px: Some(251),
            representation: Some(Representation::Cartesian),
            channels: Some(1),
            ..Expectation::default()
        };
        assert!(m.differences(1, &same).is_empty());
        let other = Expectation {
            resolution_m: Some(0.2),
            width_px: Some(501),
            channels: Some(2),
            ..same
        };
        assert_eq!(
            m.differences(1, &other),
            vec![
                "resolution_m: model has 0.4, expected 0.2",
                "width_px: model has 251, expected 501",
                "channels: model has 1, expected 2",
            ]
        );
    }
}
