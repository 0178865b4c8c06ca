"""Build a folder of objects from what defines them: the procedural categories and shape families
by seed, pybullet_data's random_urdfs by index, and the user's own mesh or URDF files. What
`gpnet data objects` writes, and how a committed label set rebuilds its objects."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from gpnet_ros.core.reserved_objects import check_dataset_source
from gpnet_ros.objects.families import FAMILIES
from gpnet_ros.objects.loaders import load_object
from gpnet_ros.objects.model import CATEGORIES, ObjectModel, write_object
from gpnet_ros.objects.procedural import generate_objects
from gpnet_ros.objects.random_urdfs import import_random_urdfs, parse_range


def build_objects(out: Path, per_category: int = 0, seed: int = 0, categories: Sequence[str] | None = None,
                  per_family: int = 0, random_urdfs: str = "", files: Sequence[Path] = (),
                  progress: bool = False, shape_version: int = 2) -> list[ObjectModel]:
    """Write the objects (``<name>.json``, the mesh, its convex parts) into ``out``; returns them.
    ``random_urdfs``: an index range such as "0-399" ('' = none; the reserved 400-999 raise
    ValueError before anything is written, as does a reserved file). ``shape_version``: the
    procedural builders' version (gpnet_ros.objects.procedural.SHAPE_VERSIONS)."""
    indices = parse_range(random_urdfs) if random_urdfs else range(0)
    for path in files:
        check_dataset_source(str(Path(path).resolve()))
    models = generate_objects(out, per_category, seed, list(categories or CATEGORIES), progress=progress,
                              shape_version=shape_version) if per_category else []
    if per_family:
        models += generate_objects(out, per_family, seed, FAMILIES, progress=progress, shape_version=shape_version)
    models += import_random_urdfs(indices, out, progress=progress)
    for path in files:
        model = load_object(path, out)
        write_object(model, out)
        models.append(model)
    return models
