"""The outcome of one physics trial: the label a dataset stores for each grasp (pure Python, so
that reading a dataset needs no simulator)."""
from enum import IntEnum


class TrialLabel(IntEnum):
    """Outcome of one physics trial (stored as uint8)."""

    #: Lifted and shaken; the object is still held by both pads above the table.
    SUCCESS = 0
    #: Closed on the object as planned, but it slipped / fell during lift or shake.
    FAILURE = 1
    #: The open gripper at the grasp pose penetrates the table or the object by
    #: more than the tolerance (checked geometrically before any physics).
    COLLISION = 2
    #: Closing did not end as planned: a pad missed the object, the closed width
    #: is off from the grasp width, or the contacts are far from ``c1``/``c2``.
    UNTOUCHED = 3
