"""Graspable objects: procedural generation, mesh/URDF loading, convex decomposition.

Every object is an :class:`ObjectModel` in the MODEL FRAME (metres, origin at the
centre of mass); see :mod:`gpnet_ros.objects.model` for the frames.
"""

from .decomposition import DecompositionParams, convex_parts
from .loaders import load_mesh_object, load_object, load_urdf_object
from .model import CATEGORIES, USER_CATEGORY, ObjectModel, read_object, write_object
from .procedural import (
    MAX_SIDE,
    MIN_SIDE,
    generate_object,
    generate_objects,
    sample_mesh,
)

__all__ = [
    "CATEGORIES",
    "DecompositionParams",
    "MAX_SIDE",
    "MIN_SIDE",
    "ObjectModel",
    "USER_CATEGORY",
    "convex_parts",
    "generate_object",
    "generate_objects",
    "load_mesh_object",
    "load_object",
    "load_urdf_object",
    "read_object",
    "sample_mesh",
    "write_object",
]
