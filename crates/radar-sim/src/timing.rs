//! Azimuth row timestamps with the real sensor's bursty timing.
//!
//! The antenna turns uniformly, but rows are time-stamped when their network packet
//! arrives: packets of 16 rows (10 ms of rotation) arrive with a little latency, and inside
//! a packet consecutive rows are 100-330 us apart (a few only 5-50 us). Between packets
//! there is therefore a gap of about 8 ms, exactly as in the Oxford scans. Row 0 of each
//! scan sits `packet_phase` rows into its packet (the real scans start with a 14-row packet
//! and end with a 2-row one).

use rand::Rng;

use crate::config::SensorConfig;
use crate::rng;

/// Timestamps of the rows of scan `scan` (UNIX us), strictly increasing.
pub fn row_timestamps(
    sensor: &SensorConfig,
    seed: u64,
    start_time_us: i64,
    scan: usize,
) -> Vec<i64> {
    let rows = sensor.azimuths;
    let pr = sensor.packet_rows;
    let first_global = scan * rows + sensor.packet_phase;
    let last_global = first_global + rows - 1;
    let mut out = Vec::with_capacity(rows);
    let mut p = first_global / pr;
    while p * pr <= last_global {
        let stamps = packet_timestamps(sensor, seed, start_time_us, p);
        for (r, &ts) in stamps.iter().enumerate() {
            let g = p * pr + r;
            if g >= first_global && g <= last_global {
                out.push(ts);
            }
        }
        p += 1;
    }
    out
}

/// The uniform-rotation time of global row `g` (the antenna is at that azimuth), UNIX us.
fn uniform_time(sensor: &SensorConfig, start_time_us: i64, g: usize) -> f64 {
    let row_us = sensor.rotation_period_us as f64 / sensor.azimuths as f64;
    start_time_us as f64 + (g as f64 - sensor.packet_phase as f64) * row_us
}

/// Timestamps of the rows of global packet `p`.
fn packet_timestamps(sensor: &SensorConfig, seed: u64, start_time_us: i64, p: usize) -> Vec<i64> {
    let pr = sensor.packet_rows;
    let mut rng = rng::stream(seed, rng::tag::TIMING, p as u64);
    let last_row = p * pr + pr - 1;
    let arrival = uniform_time(sensor, start_time_us, last_row) + rng.gen_range(150.0..600.0);
    let mut steps = vec![0.0f64; pr];
    for s in steps.iter_mut().skip(1) {
        *s = if rng.gen::<f64>() < 0.15 {
            rng.gen_range(5.0..50.0)
        } else {
            rng.gen_range(100.0..330.0)
        };
    }
    // row pr-1 at `arrival`, earlier rows back by the steps
    let mut ts = vec![0i64; pr];
    let mut t = arrival;
    for r in (0..pr).rev() {
        ts[r] = t.round() as i64;
        t -= steps[r];
    }
    ts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_is_bursty_like_the_real_scans() {
        let s = SensorConfig::default();
        let ts = row_timestamps(&s, 7, 1_000_000_000, 3);
        assert_eq!(ts.len(), 400);
        let d: Vec<i64> = ts.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(d.iter().all(|&x| x > 0));
        let gaps = d.iter().filter(|&&x| x > 5000).count();
        assert_eq!(gaps, 25, "gaps {gaps}");
        let span = ts[399] - ts[0];
        assert!((240_000..260_000).contains(&span), "span {span}");
        // consecutive scans continue the stream
        let next = row_timestamps(&s, 7, 1_000_000_000, 4);
        assert!(next[0] > ts[399] && next[0] - ts[399] < 10_000);
        // first packet has 14 rows
        let first_gap = d.iter().position(|&x| x > 5000).unwrap();
        assert_eq!(first_gap, 13);
    }
}
