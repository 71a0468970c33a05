"""Robot performance metrology: the paper's repeatability and ISO 9283 pose characteristics."""

from engine.metrology.iso9283 import (
    ISO_CYCLE_ORDER,
    ISO_CYCLES,
    PaperRepeatability,
    PoseCharacteristics,
    cube_positions,
    paper_repeatability,
    pose_characteristics,
)

__all__ = [
    "ISO_CYCLES",
    "ISO_CYCLE_ORDER",
    "PaperRepeatability",
    "PoseCharacteristics",
    "cube_positions",
    "paper_repeatability",
    "pose_characteristics",
]
