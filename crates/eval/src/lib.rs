//! trajectory evaluation: KITTI drift, ATE, RPE, Mahalanobis
