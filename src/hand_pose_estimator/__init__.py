"""Depth camera driver, synthetic operator/renderer, hand pose estimator network and node."""
