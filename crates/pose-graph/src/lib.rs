//! sparse SE(2) pose-graph optimisation and loop-closure index
