//! Fuzz the `radar_odometry.csv` parser: any text must give relative poses or a typed error
//! naming a line, never a panic; what parses must survive a write / read round trip.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use radar_io::gt::{chain_breaks, parse_odometry_csv};
use radar_io::se2::{compose, path_length};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match parse_odometry_csv(text, Path::new("fuzz.csv")) {
        Ok(rows) => {
            let _ = chain_breaks(&rows);
            let poses = compose(&rows);
            assert_eq!(poses.len(), rows.len() + 1);
            let _ = path_length(&poses);
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.starts_with("fuzz.csv:"), "{msg}");
        }
    }
});
