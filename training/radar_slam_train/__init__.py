"""radar-slam training: learned radar masks supervised by ground-truth odometry alone
(Masking by Moving), or directly by the simulator's labels, exported to ONNX for the Rust
odometry (DESIGN.md section 5). See training/README.md."""

__version__ = "0.1.0"
