//! `radar-slam map`: build a map from a drive, localise a drive against it, show and export
//! it (issue 16). The work is in the `radar-map` crate; this parses, calls and reports.
//!
//! - `map build <dataset> -o <map>`: SLAM over the dataset, its optimised keyframes (map-frame
//!   poses, place embeddings, compact scans) and pose-graph edges saved as a new map (an
//!   existing file is replaced atomically). `--poses gt|<csv>` takes the keyframe poses from
//!   a reference trajectory instead (a surveyed map: its drift is not the map's).
//! - `map localise <dataset> --map <map> -o <dir>`: localisation from the first scan with no
//!   initial guess; writes `poses_map.csv` and `localisation.json`. When the dataset and the
//!   map's first session both have `gt/world_poses.csv` (simulated traversals of one world),
//!   the summary includes the errors against it.
//! - `map info <map> [--json]`: sessions, keyframes, edges, extent, size.
//! - `map export <map> -o <dir>`: `keyframes.csv` and `map.png`.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use radar_io::dataset::Dataset;
use radar_io::{Pose2, TimestampUs};
use radar_map::{Map, MapPose};

use radar_session::RunConfig;

/// Arguments of `radar-slam map`.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: MapCommand,
}

/// What `map build` and `map localise` both read: a dataset, its configuration, the output style.
#[derive(clap::Args)]
struct SessionInput {
    /// Dataset folder.
    dataset: PathBuf,
    /// Run configuration (TOML, as `radar-slam run -c`).
    #[arg(short, long)]
    config: Option<PathBuf>,
    /// Print one JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Subcommand)]
enum MapCommand {
    /// Run SLAM over a dataset and save its keyframes as a new map.
    Build {
        #[command(flatten)]
        input: SessionInput,
        /// The map file to write (replaced atomically if it exists).
        #[arg(short, long)]
        output: PathBuf,
        /// Keyframe poses from a reference trajectory instead of the SLAM estimate (a
        /// surveyed map): `gt` = the dataset's ground truth chained, or a CSV with the header
        /// `radar_timestamp,x,y,yaw` and one row per scan in any one frame (as
        /// `gt/world_poses.csv`, or an INS export); every keyframe's scan must be in it.
        #[arg(long, value_name = "gt|FILE")]
        poses: Option<String>,
    },
    /// Localise a dataset against a map: poses_map.csv and localisation.json.
    Localise {
        #[command(flatten)]
        input: SessionInput,
        /// The prior map.
        #[arg(long)]
        map: PathBuf,
        /// Output folder (created).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Print a map's sessions, keyframes, edges, extent and size.
    Info {
        /// The map file.
        map: PathBuf,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Write keyframes.csv and map.png of a map into a folder.
    Export {
        /// The map file.
        map: PathBuf,
        /// Output folder (created).
        #[arg(short, long)]
        output: PathBuf,
    },
}

/// Runs `radar-slam map`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        MapCommand::Build {
            input,
            output,
            poses,
        } => build(
            &input.dataset,
            &output,
            input.config.as_deref(),
            poses.as_deref(),
            input.json,
        ),
        MapCommand::Localise { input, map, output } => localise(
            &input.dataset,
            &map,
            &output,
            input.config.as_deref(),
            input.json,
        ),
        MapCommand::Info { map, json } => info(&map, json),
        MapCommand::Export { map, output } => {
            let m = Map::load(&map)?;
            radar_map::export::export(&m, &output)?;
            say!(
                "wrote {} and {}",
                output.join("keyframes.csv").display(),
                output.join("map.png").display()
            );
            Ok(())
        }
    }
}

fn read_config(path: Option<&Path>) -> anyhow::Result<RunConfig> {
    match path {
        Some(p) => RunConfig::read(p),
        None => Ok(RunConfig::default()),
    }
}

/// The dataset's scans in order, decoded one at a time.
fn scans(dataset: &Dataset) -> impl Iterator<Item = radar_map::Result<radar_io::PolarScan>> + '_ {
    (0..dataset.len()).map(move |i| dataset.read_scan(i).map_err(radar_map::MapError::from))
}

/// The reference trajectory of `map build --poses`: `gt` (the dataset's ground truth,
/// chained) or a `radar_timestamp,x,y,yaw` CSV.
fn surveyed_poses(dataset: &Dataset, poses: &str) -> anyhow::Result<Vec<(TimestampUs, Pose2)>> {
    if poses == "gt" {
        let gt = dataset.gt_trajectory();
        anyhow::ensure!(
            !gt.is_empty(),
            "--poses gt: {} has no ground truth covering its scans",
            dataset.root().display()
        );
        return Ok(gt.iter().map(|p| (p.radar_timestamp, p.pose)).collect());
    }
    let rows = radar_sim::read_world_poses(Path::new(poses))
        .with_context(|| format!("--poses: reading {poses}"))?;
    Ok(rows.iter().map(|p| (p.radar_timestamp, p.pose)).collect())
}

fn build(
    dataset: &Path,
    output: &Path,
    config: Option<&Path>,
    poses: Option<&str>,
    json: bool,
) -> anyhow::Result<()> {
    let config = read_config(config)?;
    let data = Dataset::open(dataset).with_context(|| format!("opening {}", dataset.display()))?;
    // read before the run: a bad file fails in a second, not after the SLAM
    let survey = poses.map(|p| surveyed_poses(&data, p)).transpose()?;
    let started = std::time::Instant::now();
    let name = dataset
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "session".into());
    let source = dataset.display().to_string();
    let (mut session, result) = radar_map::map_session(scans(&data), &config.slam, &name, &source)?;
    if let (Some(survey), Some(p)) = (&survey, poses) {
        session
            .use_surveyed_poses(survey)
            .with_context(|| format!("--poses {p}"))?;
    }
    let mut map = Map::new(config.slam.place_recognition.clone());
    map.add_session(session, &Pose2::identity())?;
    map.save(output)?;
    let summary = map.summary(Some(output))?;
    if json {
        let mut v = serde_json::to_value(&summary)?;
        v["elapsed_s"] = serde_json::json!(started.elapsed().as_secs_f64());
        v["loop_closures"] = serde_json::json!(result.loop_closures.len());
        say!("{}", serde_json::to_string(&v)?);
    } else {
        say!(
            "wrote {}: {} keyframes of {} scans, {} loop closures, {:.1} MB, in {:.1} s",
            output.display(),
            summary.keyframes,
            result.trajectory.len(),
            result.loop_closures.len(),
            summary.file_bytes as f64 / 1e6,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// World ground truth of a simulated dataset, when it has one.
pub(crate) fn world_poses(dataset: &Path) -> Option<Vec<(TimestampUs, Pose2)>> {
    let path = dataset.join("gt").join(radar_sim::WORLD_POSES_FILE);
    let poses = radar_sim::read_world_poses(&path).ok()?;
    Some(poses.iter().map(|p| (p.radar_timestamp, p.pose)).collect())
}

/// Writes `poses_map.csv`: `radar_timestamp,x,y,yaw,cov_xx,cov_xy,cov_xyaw,cov_yy,cov_yyaw,
/// cov_yawyaw,localised` (map frame; rows before the first fix carried back from it by
/// odometry with `localised = 0`; no rows at all when never fixed).
pub(crate) fn write_poses_map(path: &Path, poses: &[MapPose]) -> anyhow::Result<()> {
    let mut text = String::from(
        "radar_timestamp,x,y,yaw,cov_xx,cov_xy,cov_xyaw,cov_yy,cov_yyaw,cov_yawyaw,localised\n",
    );
    for p in poses {
        let Some(pose) = p.pose else { continue };
        let v = pose.translation.vector;
        let [xx, xy, xyaw, yy, yyaw, yawyaw] = radar_io::gt::covariance_upper(&p.covariance);
        text.push_str(&format!(
            "{},{:.6},{:.6},{:.9},{xx:.9e},{xy:.9e},{xyaw:.9e},{yy:.9e},{yyaw:.9e},{yawyaw:.9e},{}\n",
            p.radar_timestamp,
            v.x,
            v.y,
            pose.rotation.angle(),
            u8::from(p.localised)
        ));
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

fn localise(
    dataset: &Path,
    map_path: &Path,
    output: &Path,
    config: Option<&Path>,
    json: bool,
) -> anyhow::Result<()> {
    let config = read_config(config)?;
    let map = Map::load(map_path)?;
    let data = Dataset::open(dataset).with_context(|| format!("opening {}", dataset.display()))?;
    std::fs::create_dir_all(output).with_context(|| format!("creating {}", output.display()))?;
    let map_world = map_world_pose(&map);
    let started = std::time::Instant::now();
    let (mut poses, stats, result) =
        radar_map::localise_session(scans(&data), &config.slam, map, &config.localisation)?;
    let elapsed = started.elapsed().as_secs_f64();
    let metrics = match (world_poses(dataset), map_world) {
        (Some(gt), Some(t_world_map)) => Some(radar_map::evaluate(&poses, &gt, &t_world_map, 5.0)),
        _ => None,
    };
    radar_map::backfill(&mut poses, &result.odometry);
    write_poses_map(&output.join("poses_map.csv"), &poses)?;
    let summary = serde_json::json!({
        "map": map_path.display().to_string(),
        "dataset": dataset.display().to_string(),
        "scans": stats.scans,
        "first_fix_frame": stats.first_fix_frame,
        "localised_share": stats.localised as f64 / stats.scans.max(1) as f64,
        "stats": stats,
        "metrics_vs_world_gt": metrics,
        "elapsed_s": elapsed,
    });
    let path = output.join("localisation.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)?)
        .with_context(|| format!("writing {}", path.display()))?;
    if json {
        say!("{}", serde_json::to_string(&summary)?);
    } else {
        say!(
            "{} scans: first fix at scan {}, {:.1} % localised, {} map closures, {} fixes ({} ambiguous searches, {} weak registrations) in {:.1} s",
            stats.scans,
            stats
                .first_fix_frame
                .map_or("-".to_string(), |f| f.to_string()),
            100.0 * stats.localised as f64 / stats.scans.max(1) as f64,
            stats.closures,
            stats.fixes,
            stats.ambiguous,
            stats.weak,
            elapsed
        );
        if let Some(first) = &stats.unreadable_first {
            say!(
                "warning: {} map keyframe scans could not be read and were skipped; the first: {first}",
                stats.unreadable_scans
            );
        }
        if let Some(m) = metrics {
            say!(
                "vs gt/world_poses.csv: position error median {:.3} m, p95 {:.3} m, max {:.3} m; yaw median {:.3} deg; {} false fixes (> 5 m)",
                m.position_error_median_m,
                m.position_error_p95_m,
                m.position_error_max_m,
                m.yaw_error_median_deg,
                m.false_fixes
            );
        }
        say!("wrote {}", output.join("poses_map.csv").display());
    }
    Ok(())
}

/// The map frame in the world frame, when the map's first session was a simulated dataset
/// that is still where the map says.
pub(crate) fn map_world_pose(map: &Map) -> Option<Pose2> {
    let s = map.sessions.first()?;
    let w = world_poses(Path::new(&s.source))?;
    w.iter()
        .find(|(t, _)| *t == s.first_radar_timestamp)
        .map(|(_, p)| *p)
}

fn info(path: &Path, json: bool) -> anyhow::Result<()> {
    let map = Map::load(path)?;
    let s = map.summary(Some(path))?;
    if json {
        say!("{}", serde_json::to_string(&s)?);
        return Ok(());
    }
    say!(
        "{}: schema {}, {} sessions, {} keyframes, edges: {} odometry, {} loop closure, {} inter-session",
        path.display(),
        s.schema_version,
        s.sessions.len(),
        s.keyframes,
        s.edges[0],
        s.edges[1],
        s.edges[2]
    );
    say!(
        "extent x {:.1} .. {:.1} m, y {:.1} .. {:.1} m; file {:.2} MB (scans {:.2} MB)",
        s.extent_m[0],
        s.extent_m[2],
        s.extent_m[1],
        s.extent_m[3],
        s.file_bytes as f64 / 1e6,
        s.scan_bytes as f64 / 1e6
    );
    for x in &s.sessions {
        say!(
            "  session {} {:?}: {} keyframes over {:.0} m, {} scans from {}{}",
            x.session.id,
            x.session.name,
            x.keyframes,
            x.path_m,
            x.session.scans,
            x.session.source,
            if x.session.surveyed {
                " (surveyed poses)"
            } else {
                ""
            }
        );
    }
    Ok(())
}
