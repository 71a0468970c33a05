"""Filters of the tracker's pose measurements: the paper's RMS (equation 5) and better ones."""

from engine.filters.average import average_poses, average_rotation
from engine.filters.pose_filters import BlockRms, PoseFilter, SlidingAverage
from engine.filters.rms import rms_value

__all__ = [
    "BlockRms",
    "PoseFilter",
    "SlidingAverage",
    "average_poses",
    "average_rotation",
    "rms_value",
]
