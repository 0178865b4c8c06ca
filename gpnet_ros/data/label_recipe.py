"""A label set's recipe (``config/labels_*.yaml``: the generator's settings and how each shard's
objects are built) and the one command that makes the set from it: objects, physics labels
without views (``generate_dataset``, parallel and resumable), then the committed form
(gpnet_ros.data.labels). The same recipe on another machine gives the same checksums."""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, fields
from pathlib import Path

from gpnet_ros.data.generate import GenerateConfig, generate_dataset
from gpnet_ros.data.labels import ShardRecipe, build_recipe_objects, write_label_set
from gpnet_ros.sim.trial import TRIAL_RESET

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LabelRecipe:
    generator: GenerateConfig
    shards: tuple[ShardRecipe, ...]


def read_recipe(path: Path) -> LabelRecipe:
    """The recipe in ``path`` (YAML: ``generator:`` GenerateConfig fields, ``shards:`` a list of
    ShardRecipe fields); ValueError naming the file and the key when it is wrong."""
    import yaml

    try:
        raw = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: cannot read the recipe ({exc})") from exc
    gen_keys = {f.name for f in fields(GenerateConfig)} - {"trial"}
    shard_keys = {f.name for f in fields(ShardRecipe)}
    generator = raw.get("generator") or {}
    if unknown := set(generator) - gen_keys:
        raise ValueError(f"{path}: unknown generator keys {sorted(unknown)}")
    shards = raw.get("shards") or []
    if not shards:
        raise ValueError(f"{path}: no shards")
    for s in shards:
        if unknown := set(s) - shard_keys:
            raise ValueError(f"{path}: unknown shard keys {sorted(unknown)}")
        if "name" not in s:
            raise ValueError(f"{path}: a shard without a name")
    return LabelRecipe(GenerateConfig(**generator), tuple(ShardRecipe(**s) for s in shards))


#: Mesh and robot files a folder of the user's own objects may hold.
OWN_SUFFIXES = (".obj", ".stl", ".ply", ".urdf")


def own_objects_recipe(paths: list[Path], name: str = "own", grasps_per_object: int = 200) -> LabelRecipe:
    """A recipe for the user's own objects: the given files, or every mesh / URDF in the given
    folders (sorted), labelled as dataset v2 is (no views), 20 % validation and 20 % test."""
    files = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(str(f) for f in p.iterdir() if f.suffix.lower() in OWN_SUFFIXES)
        elif p.is_file():
            files.append(str(p))
        else:
            raise ValueError(f"{p}: no such file or folder")
    if not files:
        raise ValueError(f"no {'/'.join(OWN_SUFFIXES)} files in {[str(p) for p in paths]}")
    return LabelRecipe(GenerateConfig(grasps_per_object=grasps_per_object, views=0, test_fraction=0.2,
                                      val_fraction=0.2), (ShardRecipe(name, files=tuple(files)),))


def make_label_set(recipe: LabelRecipe, work: Path, out: Path, workers: int = 2) -> dict:
    """Build every shard's objects into ``work/<shard>/objects``, label them into
    ``work/<shard>`` (resuming what an earlier run did) and pack the set into ``out``; returns
    the label manifest. Seconds per stage are logged."""
    work = Path(work)
    done = []
    for shard in recipe.shards:
        t0 = time.perf_counter()
        objects = build_recipe_objects(shard, work / shard.name / "objects", progress=True)
        t1 = time.perf_counter()
        generate_dataset(objects, work / shard.name, recipe.generator, workers=workers)
        log.info("shard %s: objects %.0f s, labels %.0f s", shard.name, t1 - t0, time.perf_counter() - t1)
        done.append((shard, work / shard.name))
    # the manifest records how the trials started (gpnet_ros.sim.trial.TRIAL_RESET; older sets: 1)
    return write_label_set(out, done, {**recipe.generator.to_dict(), "trial_reset": TRIAL_RESET})
