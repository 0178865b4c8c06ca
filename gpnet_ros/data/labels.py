"""The committed grasp labels (``labels/<set>/``): compact, versioned, checksummed, rebuildable.

A label set is what ``gpnet data generate`` computed for its objects, without views: one file
per shard (``<shard>.npz``: every object's grasps concatenated, with per-object offsets, poses
and definitions) and ``manifest.json`` (format and version, the generator's config, each
shard's object recipe, i.e. the ``gpnet data objects`` arguments that build its objects, each
shard file's sha256, and per object its split, counts and the checksum of its mesh and convex
parts). Objects are not committed: :func:`rebuild_objects` builds them again from the recipe
and refuses one whose mesh checksum differs from the manifest's, naming it (another trimesh,
another pybullet_data). Views are not stored at all: training renders them online.

Shard files are written byte for byte the same from the same labels (zip entries with a fixed
date), so a label set regenerated from scratch has the committed checksums.

Arrays of a shard file (K objects, G grasps in all; object frame, metres, quaternions x, y, z, w):
``names``, ``categories``, ``splits`` (K,) str; ``definitions`` (K,) JSON str (the object's
description without machine paths); ``meta`` (K,) JSON str (seed, settled, generator version);
``offsets`` (K + 1,) int64 (object k's grasps are rows offsets[k]:offsets[k + 1]);
``T_world_model``, ``T_world_object`` (K, 4, 4); and the grasp arrays of
:data:`gpnet_ros.data.storage.GRASP_KEYS` plus ``grasp_depths``, (G, ...).
"""
from __future__ import annotations

import hashlib
import io
import json
import logging
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gpnet_ros.core.atomic_io import atomic_write_bytes
from gpnet_ros.core.grasp_frame import GraspPoses, backed_off
from gpnet_ros.core.rotations import quat_xyzw_to_rotation_batch
from gpnet_ros.data.storage import GRASP_KEYS, DatasetError, canonical_json, read_manifest, read_record, sha256_file

if TYPE_CHECKING:  # the simulator only where a pose is built (stable_pose)
    from gpnet_ros.sim.world import StablePose

LABELS_FORMAT = "gpnet_ros.labels"
LABELS_VERSION = 1
LABEL_KEYS = GRASP_KEYS + ("grasp_depths",)
OBJECT_KEYS = ("names", "categories", "splits", "definitions", "meta", "offsets", "T_world_model", "T_world_object")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


log = logging.getLogger(__name__)


class LabelError(DatasetError):
    """A label file or manifest is missing, corrupt or of another version, or an object cannot be
    rebuilt as the manifest describes it; the message names the file or the object."""


@dataclass(frozen=True)
class ShardRecipe:
    """How a shard's objects are built (gpnet_ros.objects.build.build_objects's arguments)."""

    name: str
    seed: int = 0
    per_category: int = 0
    categories: tuple[str, ...] = ()   # () = all eight
    per_family: int = 0
    random_urdfs: str = ""
    files: tuple[str, ...] = ()         # the user's own meshes / URDFs, as given (relative to the working folder)
    shape_version: int = 2              # the procedural builders' (objects.procedural.SHAPE_VERSIONS)

    def __post_init__(self) -> None:
        object.__setattr__(self, "categories", tuple(self.categories))
        object.__setattr__(self, "files", tuple(str(f) for f in self.files))

    def to_dict(self) -> dict:
        """The recipe as stored in a manifest; ``shape_version`` only when it is not 2, so that
        the recipes of the label sets made before it existed read back unchanged."""
        d = {**asdict(self), "categories": list(self.categories), "files": list(self.files)}
        if d["shape_version"] == 2:
            del d["shape_version"]
        return d


def object_files(objects_dir: Path, definition: dict) -> list[Path]:
    """An object's mesh, then its convex parts, in order (what the physics and the renderer
    load); LabelError naming the object when one is missing."""
    paths = [Path(objects_dir) / rel for rel in [definition["mesh_path"], *definition.get("collision_paths", [])]]
    for path in paths:
        if not path.is_file():
            raise LabelError(f"object {definition['name']}: {path} is missing")
    return paths


def object_checksum(objects_dir: Path, definition: dict) -> str:
    """sha256 of an object's files (:func:`object_files`), each preceded by its file name."""
    h = hashlib.sha256()
    for path in object_files(objects_dir, definition):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def portable_definition(definition: dict) -> dict:
    """The object's description without what depends on the machine: the mesh's file name only,
    no convex-part paths (the rebuild makes them), pybullet_data sources relative to it."""
    d = {k: v for k, v in definition.items() if k != "collision_paths"}
    d["mesh_path"] = Path(d["mesh_path"]).name
    source = str(d.get("source", ""))
    if "pybullet_data/" in source:
        d["source"] = "pybullet_data/" + source.split("pybullet_data/", 1)[1]
    return d


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An .npz that np.load reads, the same bytes for the same arrays (fixed entry dates)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(arrays[key]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def pack_shard(dataset: Path) -> tuple[dict[str, np.ndarray], list[dict]]:
    """The arrays of one shard file from a generated dataset folder (its manifest, grasps and
    objects), and per object its manifest entry (name, category, split, grasps, positives,
    mesh checksum). Objects without grasps are kept (they tell the rebuild what to expect)."""
    dataset = Path(dataset)
    manifest = read_manifest(dataset)
    cols: dict[str, list] = {k: [] for k in LABEL_KEYS}
    objs: dict[str, list] = {k: [] for k in OBJECT_KEYS if k != "offsets"}
    offsets, entries = [0], []
    for e in sorted(manifest["objects"], key=lambda e: e["name"]):
        rec = read_record(dataset / e["file"], e["sha256"])
        info = rec.object_info
        for k in LABEL_KEYS:
            cols[k].append(rec.arrays[k])
        offsets.append(offsets[-1] + rec.num_grasps)
        definition = portable_definition(info)
        objs["names"].append(e["name"])
        objs["categories"].append(e["category"])
        objs["splits"].append(e["split"])
        objs["definitions"].append(json.dumps(definition, sort_keys=True))
        objs["meta"].append(json.dumps(rec.meta, sort_keys=True))
        objs["T_world_model"].append(rec.arrays["T_world_model"])
        objs["T_world_object"].append(rec.arrays["T_world_object"])
        object_json = dataset / e["object"]   # its paths are relative to its folder
        object_def = json.loads(object_json.read_text())
        entries.append({"name": e["name"], "category": e["category"], "split": e["split"], "grasps": rec.num_grasps,
                        "positives": int(e.get("positives", 0)),
                        "mesh_sha256": object_checksum(object_json.parent, object_def),
                        "mesh_geometry": object_geometry(object_json.parent, object_def)})
    arrays = {k: np.concatenate(v) if v else np.zeros(0, np.float32) for k, v in cols.items()}
    arrays.update({k: np.array(v) for k, v in objs.items()})
    arrays["offsets"] = np.array(offsets, dtype=np.int64)
    return arrays, entries


def write_label_set(root: Path, shards: list[tuple[ShardRecipe, Path]], generator: dict) -> dict:
    """Pack every (recipe, generated dataset folder) into ``root/<shard>.npz`` and write
    ``root/manifest.json``; returns the manifest. ``generator``: the GenerateConfig (as a dict)
    the datasets were made with."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    shard_entries = []
    for recipe, dataset in shards:
        arrays, objects = pack_shard(dataset)
        data = _npz_bytes(arrays)
        atomic_write_bytes(root / f"{recipe.name}.npz", data)
        shard_entries.append({"recipe": recipe.to_dict(), "file": f"{recipe.name}.npz",
                              "sha256": hashlib.sha256(data).hexdigest(), "objects": objects,
                              "grasps": int(len(arrays["grasp_labels"]))})
    manifest = {"format": LABELS_FORMAT, "version": LABELS_VERSION, "generator": generator, "shards": shard_entries,
                "counts": _counts(shard_entries)}
    manifest["manifest_id"] = label_manifest_id(manifest)
    atomic_write_bytes(root / "manifest.json", canonical_json(manifest).encode())
    return manifest


def label_manifest_id(manifest: dict) -> str:
    """The label set's id: 16 hex digits of the sha256 of its manifest without the id itself and
    without the objects' ``mesh_geometry`` (a check's aid, added to sets made before it: their
    ids stay those that checkpoints trained on them record)."""
    body = {k: v for k, v in manifest.items() if k != "manifest_id"}
    body["shards"] = [{**s, "objects": [{k: v for k, v in o.items() if k != "mesh_geometry"} for o in s["objects"]]}
                      for s in manifest["shards"]]
    return hashlib.sha256(canonical_json(body).encode()).hexdigest()[:16]


def _counts(shards: list[dict]) -> dict:
    objects = [o for s in shards for o in s["objects"]]
    by_split = {sp: sum(o["split"] == sp for o in objects) for sp in ("train", "val", "test")}
    return {"objects": len(objects), **by_split, "grasps": sum(o["grasps"] for o in objects),
            "positives": sum(o["positives"] for o in objects)}


def label_set_folder(root: Path | str) -> Path:
    """The folder of a label set given as ``labels/<set>`` or, to use some of its shards only,
    ``labels/<set>:<shard>,<shard>`` (:func:`read_label_manifest`)."""
    return Path(str(root).partition(":")[0])


def _shard_selection(root: Path | str) -> tuple[str, ...]:
    """The shard names after ``:`` in ``root`` (() = every shard); LabelError when ``:`` names none."""
    text = str(root)
    if ":" not in text:
        return ()
    names = tuple(n for n in text.partition(":")[2].split(",") if n)
    if not names:
        raise LabelError(f"{text}: no shard names after ':' (labels/<set>:<shard>,<shard>)")
    return names


def is_label_set(root: Path) -> bool:
    """Whether ``root`` (a folder, or ``folder:shard,...``) has a label-set manifest (else it may
    be a generated dataset)."""
    try:
        return json.loads((label_set_folder(root) / "manifest.json").read_text()).get("format") == LABELS_FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def read_label_manifest(root: Path) -> dict:
    """``root/manifest.json`` of a label set; LabelError naming it when missing, corrupt or of
    another format or version. ``root`` may name some shards only, ``labels/<set>:<shard>,...``:
    the manifest then lists those shards, in its own order, under the id
    ``<manifest id>:<shard>,...`` (e.g. one set's shards beside another set that replaces the
    rest: ``--data labels/gpnet_v2:random_urdfs,families labels/gpnet_v3_categories``)."""
    selection = _shard_selection(root)
    folder = label_set_folder(root)
    path = folder / "manifest.json"
    if not path.is_file():
        raise LabelError(f"{path} is missing: is {folder} a gpnet_ros label set?")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise LabelError(f"{path} is corrupt: {exc}") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != LABELS_FORMAT:
        raise LabelError(f"{path} is not a gpnet_ros label manifest")
    if manifest.get("version") != LABELS_VERSION:
        raise LabelError(f"{path} has label version {manifest.get('version')}; this gpnet_ros reads "
                         f"{LABELS_VERSION}")
    if selection:
        have = [s["recipe"]["name"] for s in manifest["shards"]]
        if unknown := [n for n in selection if n not in have]:
            raise LabelError(f"{root}: no shard {unknown} in {folder} (shards: {have})")
        shards = [s for s in manifest["shards"] if s["recipe"]["name"] in selection]
        manifest = {**manifest, "shards": shards, "counts": _counts(shards),
                    "manifest_id": f"{manifest['manifest_id']}:{','.join(n for n in have if n in selection)}"}
    return manifest


def shard_entry(manifest: dict, shard: str) -> dict:
    for s in manifest["shards"]:
        if s["recipe"]["name"] == shard:
            return s
    raise LabelError(f"no shard '{shard}' in the label set (shards: {[s['recipe']['name'] for s in manifest['shards']]})")


def load_shard(root: Path, shard: str, manifest: dict | None = None) -> dict[str, np.ndarray]:
    """The arrays of ``root/<shard>.npz``, checked against the manifest (checksum, keys, counts)."""
    manifest = manifest or read_label_manifest(root)
    entry = shard_entry(manifest, shard)
    folder = label_set_folder(root)
    path = folder / entry["file"]
    if not path.is_file():
        raise LabelError(f"label file {path} is missing")
    if sha256_file(path) != entry["sha256"]:
        raise LabelError(f"label file {path} is corrupt: its sha256 differs from {folder / 'manifest.json'}")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # a checksum collision aside, only a manifest written for another file
        raise LabelError(f"label file {path} cannot be read ({exc.__class__.__name__}: {exc})") from exc
    missing = [k for k in LABEL_KEYS + OBJECT_KEYS if k not in arrays]
    if missing:
        raise LabelError(f"label file {path} lacks {missing}")
    names = [o["name"] for o in entry["objects"]]
    if list(arrays["names"]) != names or int(arrays["offsets"][-1]) != len(arrays["grasp_labels"]):
        raise LabelError(f"label file {path} does not hold the objects its manifest lists")
    return arrays


def object_rows(arrays: dict[str, np.ndarray], k: int) -> slice:
    """The grasp rows of object ``k`` of a shard's arrays (:func:`load_shard`)."""
    return slice(int(arrays["offsets"][k]), int(arrays["offsets"][k + 1]))


def stable_pose(arrays: dict[str, np.ndarray], k: int) -> "StablePose":
    """Object ``k``'s resting pose as labelled (its settle seed from the record's meta)."""
    from gpnet_ros.sim.world import StablePose

    seed = int(json.loads(str(arrays["meta"][k]))["seed"])
    return StablePose(str(arrays["names"][k]), seed, arrays["T_world_model"][k], arrays["T_world_object"][k])


def trialled_grasps(arrays: dict[str, np.ndarray], rows: slice) -> GraspPoses:
    """The grasps of ``rows`` as their trials placed the gripper (OBJECT frame): the stored
    centres backed off by each trial's depth along the approach, their rotations and widths."""
    R = quat_xyzw_to_rotation_batch(arrays["grasp_quats_xyzw"][rows].astype(float)).reshape(-1, 3, 3)
    centres = backed_off(arrays["grasp_centres"][rows].astype(float), R, arrays["grasp_depths"][rows])
    return GraspPoses(centres, R, arrays["grasp_widths"][rows].astype(float))


def verify_labels(root: Path) -> list[str]:
    """Every shard file of the label set read and checked against the manifest; the problems
    (empty: all good). A manifest that cannot be read raises LabelError."""
    manifest = read_label_manifest(root)
    problems = []
    for s in manifest["shards"]:
        try:
            load_shard(root, s["recipe"]["name"], manifest)
        except LabelError as exc:
            problems.append(str(exc))
    return problems


def build_recipe_objects(recipe: ShardRecipe, out: Path, progress: bool = False) -> Path:
    """Build ``recipe``'s objects into ``out`` unless ``out`` already holds them (its ``.built``
    file names the recipe it was built from); returns ``out``."""
    from gpnet_ros.objects.build import build_objects

    out = Path(out)
    done = out / ".built"
    if not done.is_file() or done.read_text() != canonical_json(recipe.to_dict()):
        build_objects(out, recipe.per_category, recipe.seed, recipe.categories or None, recipe.per_family,
                      recipe.random_urdfs, [Path(f) for f in recipe.files], progress=progress,
                      shape_version=recipe.shape_version)
        done.write_text(canonical_json(recipe.to_dict()))
    return out


def rebuild_objects(root: Path, shard: str, out: Path, manifest: dict | None = None, progress: bool = False) -> Path:
    """Build the objects of ``shard`` into ``out`` from its recipe (nothing is rebuilt when
    ``out`` already holds them) and check each one's mesh checksum against the manifest;
    returns ``out``. LabelError naming the object when one is missing or differs.

    An object whose files differ from the checksum while their geometry agrees with the
    manifest's ``mesh_geometry`` (:func:`object_geometry`) is accepted with a warning: a machine
    whose floating point differs in the last bits (numpy's vectorised sin, cos and arcsin do
    between CPUs) writes vertices that differ in a few ninth decimals; the labels hold for it.
    Another trimesh or pybullet_data changes the triangles or moves vertices by far more."""
    manifest = manifest or read_label_manifest(root)
    entry = shard_entry(manifest, shard)
    out = build_recipe_objects(ShardRecipe(**entry["recipe"]), out, progress)
    near = []
    for o in entry["objects"]:
        path = out / f"{o['name']}.json"
        if not path.is_file():
            raise LabelError(f"object {o['name']} of shard '{shard}' was not rebuilt (no {path})")
        definition = json.loads(path.read_text())
        got = object_checksum(out, definition)
        if got == o["mesh_sha256"]:
            continue
        if "mesh_geometry" not in o or not same_geometry(object_geometry(out, definition), o["mesh_geometry"]):
            raise LabelError(f"object {o['name']} of shard '{shard}' rebuilt differently: its mesh checksum "
                             f"{got[:16]} differs from the manifest's {o['mesh_sha256'][:16]} ({path})")
        near.append(o["name"])
    if near:
        log.warning("shard '%s': %d object(s) rebuilt with files that differ from the manifest's checksums while "
                    "their triangles and vertex moments agree to %.0e (this machine's floating point): %s",
                    shard, len(near), GEOMETRY_TOLERANCE, ", ".join(near))
    return out


#: Largest difference of a vertex moment (m, m^2) between geometries that agree (same_geometry).
GEOMETRY_TOLERANCE = 1e-8


def object_geometry(objects_dir: Path, definition: dict) -> str:
    """One line on an object's files (:func:`object_files`): their vertex counts, 16 hex digits of the sha256 of their other
    lines (the triangles, exactly), then the first and second moments (mean x, y, z; mean xx,
    yy, zz, xy, yz, zx; m, m^2) of the mesh's vertices and of all parts' vertices together,
    which float rounding moves by far less than GEOMETRY_TOLERANCE."""
    counts, faces, verts = [], hashlib.sha256(), []
    for path in object_files(objects_dir, definition):
        lines = path.read_text().splitlines()
        v = np.array([[float(x) for x in ln.split()[1:4]] for ln in lines if ln.startswith("v ")]).reshape(-1, 3)
        faces.update("\n".join(ln for ln in lines if not ln.startswith(("v ", "#"))).encode())
        counts.append(str(len(v)))
        verts.append(v)
    parts = np.concatenate(verts[1:]) if len(verts) > 1 else np.zeros((0, 3))
    moments = [_moments(verts[0]), _moments(parts)]
    return f"{','.join(counts)} {faces.hexdigest()[:16]} " + " ".join(f"{m:.9e}" for m in np.concatenate(moments))


def _moments(v: np.ndarray) -> np.ndarray:
    """(9,) mean x, y, z; mean xx, yy, zz, xy, yz, zx of points (N, 3) (zeros when N = 0)."""
    if len(v) == 0:
        return np.zeros(9)
    return np.concatenate([v.mean(axis=0), (v * v).mean(axis=0), (v * np.roll(v, -1, axis=1)).mean(axis=0)])


def same_geometry(a: str, b: str) -> bool:
    """Whether two :func:`object_geometry` lines describe the same files up to float rounding:
    the same vertex counts and triangles, moments within GEOMETRY_TOLERANCE."""
    xs, ys = str(a).split(), str(b).split()
    if xs[:2] != ys[:2] or len(xs) != len(ys):
        return False
    return bool(np.allclose(np.array(xs[2:], dtype=float), np.array(ys[2:], dtype=float), rtol=0.0,
                            atol=GEOMETRY_TOLERANCE))
