//! radar keypoints, weighted SVD and place embeddings
