"""Point-cloud segmentation (Open3D): table plane and object clusters."""
