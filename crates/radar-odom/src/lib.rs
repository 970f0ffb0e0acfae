//! masked FFT correlative radar odometry with calibrated covariance
