"""State estimation: attitude, odometry, altitude and the MHE-RANSAC vision corrections."""
