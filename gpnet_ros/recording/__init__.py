"""Boundary file formats: rosbag2 (MCAP) recordings and Foxglove scene messages."""
