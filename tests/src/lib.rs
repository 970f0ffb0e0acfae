//! End-to-end tests on real and simulated data live in `tests/tests/`; this library only
//! re-exports the data-locating helpers they share.

pub use radar_io::test_data::*;
