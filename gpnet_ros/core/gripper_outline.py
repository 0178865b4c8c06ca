"""Line-segment outline of a parallel-jaw gripper at a grasp, for pictures and RViz markers."""
from __future__ import annotations

import numpy as np

#: Finger length along the approach axis and palm-stem length behind it, metres (2F-85-like).
FINGER_LENGTH = 0.04
STEM_LENGTH = 0.06


def gripper_segments(centres: np.ndarray, rotations: np.ndarray, widths: np.ndarray,
                     finger_length: float = FINGER_LENGTH, stem_length: float = STEM_LENGTH) -> np.ndarray:
    """Segments (N, 4, 2, 3) in the grasps' parent frame: finger 1, finger 2, palm bar, stem.

    The pads are centred on the grasp centre ± width/2 along the closing axis x; the fingers run
    from half a finger past the centre back along -approach (z), the palm bar joins the finger
    bases and the stem continues back along -z.
    """
    c = np.asarray(centres, float).reshape(-1, 3)
    R = np.asarray(rotations, float).reshape(-1, 3, 3)
    h = 0.5 * np.asarray(widths, float).reshape(-1, 1)
    x, z = R[:, :, 0], R[:, :, 2]
    tip1 = c - h * x + 0.5 * finger_length * z
    tip2 = c + h * x + 0.5 * finger_length * z
    base1, base2 = tip1 - finger_length * z, tip2 - finger_length * z
    mid = 0.5 * (base1 + base2)
    stem = mid - stem_length * z
    return np.stack([np.stack([tip1, base1], 1), np.stack([tip2, base2], 1),
                     np.stack([base1, base2], 1), np.stack([mid, stem], 1)], axis=1)
