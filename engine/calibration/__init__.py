"""Static kinematic calibration: the model, observability, pose selection, identification."""
