//! the embeddable radar SLAM pipeline
