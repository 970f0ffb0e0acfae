//! The `[output]` section of the run configuration file: what `radar-slam run` writes.
//!
//! The file is one TOML document: `[output]` (this) plus the sections of
//! [`radar_slam::SlamConfig`]. Unknown keys anywhere are rejected, naming the key.

use std::path::Path;

use anyhow::Context as _;
use radar_map::{LocalisationConfig, MergeConfig};
use radar_slam::SlamConfig;
use serde::{Deserialize, Serialize};

/// What `radar-slam run` writes besides the pipeline's own results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// Write `run.mcap` (Foxglove). Default true.
    pub mcap: bool,
    /// Put a Cartesian scan image into the MCAP every this many scans (0: never). Default 4
    /// (1 Hz at the Navtech's 4 Hz: the images are most of the file and of the writer's
    /// work; 1 gives every scan, about 4x the file size).
    pub mcap_image_every_scans: usize,
    /// Width and height of that image, pixels. Default 256.
    pub mcap_image_width_px: usize,
    /// Its resolution, metres per pixel (256 px * 0.5 m = +-64 m). Default 0.5.
    pub mcap_image_resolution_m: f64,
    /// Display gain: pixel = min(255, power / 255 * gain * 255). Default 3.0.
    pub mcap_image_gain: f64,
    /// The image's noise floor, as a percentile of its pixels, is subtracted and the rest
    /// stretched to 0..255 (0: no floor). Default 75.0 (most of a radar image is background;
    /// the PNG gets about half as large).
    pub mcap_image_noise_percentile: f64,
    /// Publish the keyframe trajectory (foxglove.PosesInFrame) every this many scans, and at
    /// the end. Default 40 (10 s at 4 Hz).
    pub mcap_trajectory_every_scans: usize,
    /// At most this many keypoints per scan in the MCAP point cloud. Default 500.
    pub mcap_max_keypoints: usize,
    /// Write `trajectory.png`. Default true.
    pub plot: bool,
    /// Stop the run (keeping valid outputs) once more than this many scans were skipped as
    /// unreadable or rejected. Default 100.
    pub max_skipped_scans: usize,
    /// Decoding threads reading scans ahead of the pipeline. Default 1 (the pipeline's own
    /// threads use the second core of a 2-core machine).
    pub decode_threads: usize,
    /// `--publish`: poses kept for subscribers that join late. Default 64.
    pub publish_history: usize,
    /// `--publish`: after an optimisation, republish every corrected pose at most every this
    /// many scans (and once at the end). Default 40.
    pub publish_corrections_every_scans: usize,
}

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig {
            mcap: true,
            mcap_image_every_scans: 4,
            mcap_image_width_px: 256,
            mcap_image_resolution_m: 0.5,
            mcap_image_gain: 3.0,
            mcap_image_noise_percentile: 75.0,
            mcap_trajectory_every_scans: 40,
            mcap_max_keypoints: 500,
            plot: true,
            max_skipped_scans: 100,
            decode_threads: 1,
            publish_history: 64,
            publish_corrections_every_scans: 40,
        }
    }
}

impl OutputConfig {
    /// Checks value ranges, naming the key.
    pub fn validate(&self) -> anyhow::Result<()> {
        if self.mcap_image_width_px < 2 || self.mcap_image_width_px > 4096 {
            anyhow::bail!(
                "output.mcap_image_width_px must be in 2..=4096, got {}",
                self.mcap_image_width_px
            );
        }
        for (key, v) in [
            ("mcap_image_resolution_m", self.mcap_image_resolution_m),
            ("mcap_image_gain", self.mcap_image_gain),
        ] {
            if !(v.is_finite() && v > 0.0) {
                anyhow::bail!("output.{key} must be > 0, got {v}");
            }
        }
        let p = self.mcap_image_noise_percentile;
        if !(0.0..=100.0).contains(&p) {
            anyhow::bail!("output.mcap_image_noise_percentile must be in 0..=100, got {p}");
        }
        if self.decode_threads == 0 {
            anyhow::bail!("output.decode_threads must be >= 1");
        }
        Ok(())
    }
}

/// The whole run configuration file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunConfig {
    /// The pipeline.
    pub slam: SlamConfig,
    /// The outputs.
    pub output: OutputConfig,
    /// Localisation against a prior map (`run --map`, `map localise`).
    pub localisation: LocalisationConfig,
    /// Merging a session into a prior map (`run --map --update-map`).
    pub merge: MergeConfig,
}

impl RunConfig {
    /// Parses a TOML document (see the module documentation).
    pub fn from_toml(text: &str) -> anyhow::Result<Self> {
        let mut table: toml::Table = text.parse().context("not valid TOML")?;
        let output = match table.remove("output") {
            Some(v) => OutputConfig::deserialize(v).context("in [output]")?,
            None => OutputConfig::default(),
        };
        output.validate()?;
        let localisation = match table.remove("localisation") {
            Some(v) => LocalisationConfig::deserialize(v).context("in [localisation]")?,
            None => LocalisationConfig::default(),
        };
        localisation.validate()?;
        let merge = match table.remove("merge") {
            Some(v) => MergeConfig::deserialize(v).context("in [merge]")?,
            None => MergeConfig::default(),
        };
        merge.validate()?;
        let rest = toml::to_string(&table)?;
        let slam = SlamConfig::from_toml(&rest)?;
        Ok(RunConfig {
            slam,
            output,
            localisation,
            merge,
        })
    }

    /// Reads and parses a configuration file.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
        Self::from_toml(&text).with_context(|| format!("{}", path.display()))
    }

    /// The default configuration as TOML with a comment on every key.
    pub fn documented_default() -> anyhow::Result<String> {
        let mut text = radar_slam::documented_default_toml()?;
        text.push_str(&radar_slam::config_doc::document_section(
            "output",
            &toml::Value::try_from(OutputConfig::default())?,
            OUTPUT_DOCS,
        ));
        text.push_str(&radar_slam::config_doc::document_section(
            "localisation",
            &toml::Value::try_from(LocalisationConfig::default())?,
            LOCALISATION_DOCS,
        ));
        text.push_str(&radar_slam::config_doc::document_section(
            "merge",
            &toml::Value::try_from(MergeConfig::default())?,
            MERGE_DOCS,
        ));
        Ok(text)
    }
}

/// One line of documentation per `[output]` key (the rustdoc of [`OutputConfig`]).
const OUTPUT_DOCS: &[(&str, &str)] = &[
    (
        "output",
        "What `radar-slam run` writes besides poses, closures and summary.",
    ),
    ("output.mcap", "Write run.mcap (Foxglove)."),
    (
        "output.mcap_image_every_scans",
        "A Cartesian scan image every this many scans (0: never; 4 = 1 Hz at 4 Hz).",
    ),
    (
        "output.mcap_image_width_px",
        "Image width and height, pixels.",
    ),
    (
        "output.mcap_image_resolution_m",
        "Image resolution, metres per pixel.",
    ),
    (
        "output.mcap_image_gain",
        "Display gain: pixel = min(255, power * gain).",
    ),
    (
        "output.mcap_image_noise_percentile",
        "Subtract this percentile of the image's pixels (its noise floor), stretch the rest (0: none).",
    ),
    (
        "output.mcap_trajectory_every_scans",
        "Publish the keyframe trajectory every this many scans, and at the end.",
    ),
    (
        "output.mcap_max_keypoints",
        "At most this many keypoints per scan in the point cloud.",
    ),
    ("output.plot", "Write trajectory.png."),
    (
        "output.max_skipped_scans",
        "Stop (keeping valid outputs) once more scans than this were skipped as unreadable.",
    ),
    (
        "output.publish_history",
        "--publish: poses kept for subscribers that join late.",
    ),
    (
        "output.publish_corrections_every_scans",
        "--publish: republish corrected poses after an optimisation at most every this many scans.",
    ),
    (
        "output.decode_threads",
        "Threads decoding scans ahead of the pipeline.",
    ),
];

/// One line of documentation per `[merge]` key (the rustdoc of [`MergeConfig`]).
const MERGE_DOCS: &[(&str, &str)] = &[
    (
        "merge",
        "Merging a session into a prior map (run --map --update-map).",
    ),
    (
        "merge.thin_radius_m",
        "A new keyframe this close to a keyframe of an earlier session, metres ...",
    ),
    (
        "merge.thin_yaw_deg",
        "... and within this yaw, degrees, is left out (180: position only; the radar sees all around).",
    ),
    (
        "merge.reoptimise",
        "Re-optimise the merged multi-session pose graph (false: old keyframes stay, new ones at their localised poses).",
    ),
    (
        "merge.optimise",
        "The re-optimisation: closures under DCS, chi-square check, least-squares refinement.",
    ),
    (
        "merge.optimise.max_iterations",
        "Levenberg-Marquardt iterations per solve.",
    ),
    (
        "merge.optimise.dcs_phi",
        "DCS phi on loop and inter-session closures in the robust solve (chi2 units).",
    ),
    (
        "merge.optimise.chi2_threshold",
        "A closure whose chi2 at the robust solution exceeds this is removed (99.9 % of chi2, 3 dof).",
    ),
    (
        "merge.optimise.surveyed_std_m",
        "Position accuracy of surveyed keyframes (map build --poses), metres: the prior holding each.",
    ),
    (
        "merge.optimise.surveyed_std_deg",
        "Heading accuracy of surveyed keyframes, degrees.",
    ),
];

/// One line of documentation per `[localisation]` key (the rustdoc of [`LocalisationConfig`]).
const LOCALISATION_DOCS: &[(&str, &str)] = &[
    (
        "localisation",
        "Localisation against a prior map (run --map, map localise).",
    ),
    (
        "localisation.candidates",
        "Map keyframes (most similar embeddings) registered per search.",
    ),
    (
        "localisation.rerank_candidates",
        "The embedding's nearest this many map keyframes are re-ranked by the ring-sector grid's best-shift correlation before the first `candidates` are registered (0: embedding order).",
    ),
    (
        "localisation.confirmations",
        "Agreeing hypotheses from successive searches needed for a fix.",
    ),
    (
        "localisation.fix_min_inlier_weight",
        "A search's registration becomes a hypothesis only with at least this inlier share of its match weight (as a strong loop closure) ...",
    ),
    (
        "localisation.fix_max_residual_m",
        "... and at most this RMS inlier residual, metres.",
    ),
    (
        "localisation.confirm_gate_m",
        "Two hypotheses agree when within this distance, metres ...",
    ),
    ("localisation.confirm_gate_deg", "... and this yaw, degrees."),
    (
        "localisation.ambiguity_distance_m",
        "A hypothesis is ambiguous when another accepted one at least this far away, metres ...",
    ),
    (
        "localisation.ambiguity_ratio",
        "... has at least this share of its support (inlier count).",
    ),
    (
        "localisation.closure_every_scans",
        "Scans between map-closure attempts while tracking (1 = every scan).",
    ),
    (
        "localisation.closure_radius_m",
        "Map keyframes within this distance of the predicted position are closure candidates, metres.",
    ),
    (
        "localisation.closure_gate_m",
        "A closure is used when within this distance of the prediction (or 3 sigma), metres ...",
    ),
    (
        "localisation.closure_gate_deg",
        "... and this yaw (or 3 sigma), degrees.",
    ),
    (
        "localisation.map_keyframe_sigma_m",
        "Uncertainty of a map keyframe's pose added to each closure, metres (and degrees for yaw).",
    ),
    (
        "localisation.lost_after_m",
        "Travel without a closure after which a scan is no longer localised, metres.",
    ),
    (
        "localisation.default_odometry_sigma_m",
        "Odometry sigma per scan when odometry gives none, metres (a tenth of it in radians).",
    ),
];
