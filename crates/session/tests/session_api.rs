//! The session type with a source and a sink of a test's own, on the real tiny Oxford scans:
//! every processed scan reaches the sink, keyframes seen live match the optimised result at
//! finish, an unreadable item is skipped and listed, the stop flag and `max_scans` end the
//! run, and the sink's files are listed in `summary.json`.

use std::collections::HashMap;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use radar_io::{PolarScan, Pose2, RelativePose};
use radar_session::{
    FinishEvent, RunConfig, ScanEvent, ScanSource, Session, Sink, SinkOutcome, SourceEnd,
    SourceFailed, SourceItem,
};

/// Scans from memory, with one unreadable item at `bad`.
struct MemorySource {
    scans: Vec<PolarScan>,
    next: usize,
    bad: usize,
}

impl ScanSource for MemorySource {
    fn next_item(&mut self) -> Option<Result<SourceItem, SourceFailed>> {
        let i = self.next;
        let scan = self.scans.get(i)?;
        self.next += 1;
        Some(Ok(SourceItem {
            index: i,
            radar_timestamp: scan.first_timestamp(),
            scan: if i == self.bad {
                Err("corrupt on purpose".into())
            } else {
                Ok(scan.clone())
            },
        }))
    }
    fn expected_scans(&self) -> usize {
        self.scans.len()
    }
    fn ground_truth(&self) -> Option<&[RelativePose]> {
        None
    }
    fn gt_by_timestamp(&self) -> HashMap<i64, Pose2> {
        HashMap::new()
    }
    fn name(&self) -> String {
        "memory".into()
    }
    fn description(&self) -> String {
        "memory".into()
    }
    fn end(&mut self) -> SourceEnd {
        SourceEnd {
            scans_in_input: self.scans.len(),
            ..Default::default()
        }
    }
}

/// What the sink saw.
#[derive(Default)]
struct Seen {
    decoded: Vec<usize>,
    processed: Vec<usize>,
    keyframes_live: usize,
    keyframes_final: usize,
}

struct RecordingSink(Arc<Mutex<Seen>>);

impl Sink for RecordingSink {
    fn decoded(&mut self, index: usize, _scan: &PolarScan) {
        self.0.lock().unwrap().decoded.push(index);
    }
    fn scan(&mut self, e: &ScanEvent) -> radar_session::Result<()> {
        let mut seen = self.0.lock().unwrap();
        seen.processed.push(e.index);
        seen.keyframes_live += usize::from(e.update.keyframe.is_some());
        Ok(())
    }
    fn finish(self: Box<Self>, e: &FinishEvent) -> radar_session::Result<SinkOutcome> {
        self.0.lock().unwrap().keyframes_final = e.result.keyframes.len();
        std::fs::write(e.output.join("custom.txt"), "ok").map_err(anyhow::Error::from)?;
        Ok(SinkOutcome {
            files: vec!["custom.txt".into()],
            ..Default::default()
        })
    }
}

fn tiny_scans() -> Option<Vec<PolarScan>> {
    let tiny = radar_io::test_data::oxford_tiny()?;
    let ds = radar_io::Dataset::open(&tiny).unwrap();
    Some((0..ds.len()).map(|i| ds.read_scan(i).unwrap()).collect())
}

fn run(
    scans: Vec<PolarScan>,
    stop: bool,
    max_scans: Option<usize>,
) -> (radar_session::RunOutcome, Seen, tempfile::TempDir) {
    let out = tempfile::tempdir().unwrap();
    let seen = Arc::new(Mutex::new(Seen::default()));
    let sink_seen = seen.clone();
    let mut source = MemorySource {
        scans,
        next: 0,
        bad: 2,
    };
    let outcome = Session::builder(&RunConfig::default(), out.path())
        .quiet(true)
        .max_scans(max_scans)
        .stop_flag(Arc::new(AtomicBool::new(stop)))
        .sink(move |_, _| Ok(Box::new(RecordingSink(sink_seen))))
        .build()
        .unwrap()
        .run(&mut source)
        .unwrap();
    let seen = std::mem::take(&mut *seen.lock().unwrap());
    (outcome, seen, out)
}

#[test]
fn a_custom_source_and_sink_see_every_scan_and_the_final_result() {
    let Some(scans) = tiny_scans() else { return };
    let n = scans.len();
    let (outcome, seen, out) = run(scans, false, None);
    let expected: Vec<usize> = (0..n).filter(|&i| i != 2).collect();
    assert_eq!(seen.decoded, expected);
    assert_eq!(seen.processed, expected);
    assert!(seen.keyframes_live >= 2);
    assert_eq!(seen.keyframes_live, seen.keyframes_final);
    let s = &outcome.summary;
    assert_eq!(s.scans_processed, n - 1);
    assert_eq!(s.scans_skipped.len(), 1);
    assert_eq!(s.scans_skipped[0].index, 2);
    assert_eq!(s.scans_skipped[0].reason, "corrupt on purpose");
    assert_eq!(s.outputs, ["custom.txt", "summary.json"]);
    assert!(!s.interrupted && outcome.stop_reason.is_none());
    assert!(out.path().join("custom.txt").is_file());
    assert!(out.path().join("summary.json").is_file());
    assert!(
        !out.path().join("odometry.csv").exists(),
        "no standard sinks asked for"
    );
}

#[test]
fn the_stop_flag_and_max_scans_end_the_run_and_sinks_still_finish() {
    let Some(scans) = tiny_scans() else { return };
    let (outcome, seen, out) = run(scans.clone(), true, None);
    assert!(outcome.summary.interrupted);
    assert_eq!(outcome.summary.scans_processed, 0);
    assert!(seen.processed.is_empty());
    assert!(out.path().join("custom.txt").is_file());

    let (outcome, seen, _out) = run(scans, false, Some(5));
    // five items read, one of them the unreadable one
    assert_eq!(seen.processed, [0, 1, 3, 4]);
    assert_eq!(outcome.summary.scans_processed, 4);
    assert!(!outcome.summary.interrupted);
}
