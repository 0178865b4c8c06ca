"""Convex decomposition of object meshes for PyBullet collision shapes, cached on disk.

PyBullet collides a mesh file as the convex hull of its vertices, so a concave object
(bowl, mug, bottle neck, toy car) needs several convex parts. :func:`convex_parts` writes
each part as its own .obj, in the same frame and units (metres) as the input mesh.

Strategy, in order:

1. the mesh is (nearly) convex: relative volume gap to its hull below
   ``hull_tolerance`` -> one part, the hull;
2. the mesh is already a set of closed convex bodies (e.g. a V-HACD output such as
   pybullet_data's ``duck_vhacd.obj``) -> those bodies, reused;
3. otherwise CoACD (``coacd`` package) when installed, else ``pybullet.vhacd``.

Cache: ``<out_dir>/<key>/part_NNN.obj`` plus ``parts.json``, where ``key`` is the
SHA-256 of the mesh file's bytes and the decomposition parameters. A finished folder is
moved into place atomically, so concurrent callers never see half a decomposition.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from .meshio import export_obj, is_convex_body, is_solid, load_trimesh, repair

#: Version of the decomposition recipe; part of the cache key.
RECIPE_VERSION = 1


@dataclass(frozen=True)
class DecompositionParams:
    """Parameters of :func:`convex_parts` (all are part of the cache key).

    Attributes:
        method: ``"auto"`` (CoACD if importable, else V-HACD), ``"coacd"``, ``"vhacd"``
            or ``"hull"`` (always one convex hull).
        threshold: CoACD concavity threshold (fraction of the bounding-box diagonal).
        max_parts: CoACD merges its parts down to at most this many (PyBullet's V-HACD
            has no such limit; its parts are all kept, as dropping any leaves holes).
        seed: CoACD random seed.
        hull_tolerance: a mesh whose volume is within this fraction of its convex hull's
            is treated as convex (one part).
    """

    method: str = "auto"
    threshold: float = 0.06
    max_parts: int = 24
    seed: int = 0
    hull_tolerance: float = 0.05


def _coacd_available() -> bool:
    try:
        import coacd  # noqa: F401
    except ImportError:
        return False
    return True


def cache_key(mesh_path: Path, params: DecompositionParams) -> str:
    """SHA-256 (hex) of the mesh file bytes, the parameters and the recipe version."""
    digest = hashlib.sha256(Path(mesh_path).read_bytes())
    meta = dict(asdict(params), recipe=RECIPE_VERSION)
    digest.update(json.dumps(meta, sort_keys=True).encode("utf-8"))
    return digest.hexdigest()


def convex_parts(
    mesh_path: Path,
    out_dir: Path,
    params: DecompositionParams | None = None,
) -> tuple[Path, ...]:
    """Convex parts of the mesh at ``mesh_path``, one .obj each, cached under ``out_dir``.

    The parts are in the input mesh's frame and units. A second call with the same file
    contents and parameters returns the cached files without recomputing.

    Raises:
        FileNotFoundError: ``mesh_path`` does not exist.
        ValueError: unsupported suffix, unknown method, or a mesh without triangles.
    """
    params = params or DecompositionParams()
    if params.method not in ("auto", "coacd", "vhacd", "hull"):
        raise ValueError(f"unknown decomposition method {params.method!r}")
    mesh_path = Path(mesh_path)
    if not mesh_path.is_file():
        raise FileNotFoundError(f"mesh file not found: {mesh_path}")
    out_dir = Path(out_dir)
    folder = out_dir / cache_key(mesh_path, params)[:24]
    cached = _read_manifest(folder)
    if cached is not None:
        return cached

    mesh = repair(load_trimesh(mesh_path))
    pieces = decompose(mesh, params)
    meta = {"source": str(mesh_path), "params": asdict(params)}
    return store_parts(pieces, folder, meta)


def store_parts(
    pieces: list[trimesh.Trimesh], folder: Path, meta: dict | None = None
) -> tuple[Path, ...]:
    """Write the convex hull of each piece as ``folder/part_NNN.obj`` plus ``parts.json``.

    The folder is assembled under a temporary name and renamed into place, so it is
    either complete or absent; when it already holds a complete set, that set is kept
    and returned. Returns the part paths.
    """
    if not pieces:
        raise ValueError(f"no convex parts to store in {folder}")
    cached = _read_manifest(folder)
    if cached is not None:
        return cached
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=".tmp_"))
    try:
        names = []
        for i, piece in enumerate(pieces):
            name = f"part_{i:03d}.obj"
            export_obj(piece.convex_hull, tmp / name)
            names.append(name)
        manifest = dict(meta or {}, parts=names)
        (tmp / "parts.json").write_text(json.dumps(manifest, indent=2) + "\n")
        try:
            os.rename(tmp, folder)  # atomic; fails if another process got there first
        except OSError:
            if _read_manifest(folder) is None:
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    result = _read_manifest(folder)
    assert result is not None
    return result


def _read_manifest(folder: Path) -> tuple[Path, ...] | None:
    """Part paths of a finished cache folder, or None when absent or incomplete."""
    manifest = folder / "parts.json"
    if not manifest.is_file():
        return None
    try:
        names = json.loads(manifest.read_text())["parts"]
    except (json.JSONDecodeError, KeyError):
        return None
    paths = tuple(folder / n for n in names)
    if not paths or not all(p.is_file() for p in paths):
        return None
    return paths


def decompose(mesh: trimesh.Trimesh, params: DecompositionParams) -> list[trimesh.Trimesh]:
    """Convex pieces of ``mesh`` (same frame) following the module's strategy; no caching."""
    if params.method == "hull":
        return [mesh.convex_hull]
    if is_solid(mesh) and is_convex_body(mesh, params.hull_tolerance):
        return [mesh.convex_hull]
    bodies = split_convex_bodies(mesh, params.hull_tolerance)
    if bodies is not None:
        return bodies
    method = params.method
    if method == "auto":
        method = "coacd" if _coacd_available() else "vhacd"
    pieces = _run_coacd(mesh, params) if method == "coacd" else _run_vhacd(mesh, params)
    if not pieces:
        return [mesh.convex_hull]
    return pieces


def split_convex_bodies(
    mesh: trimesh.Trimesh, rel_tol: float = 0.03
) -> list[trimesh.Trimesh] | None:
    """The mesh's connected bodies when there are several and each is closed and convex
    (an existing decomposition, as V-HACD writes); otherwise None."""
    bodies = mesh.split(only_watertight=False)
    if len(bodies) < 2:
        return None
    if all(is_convex_body(b, rel_tol) for b in bodies):
        return list(bodies)
    return None


def _run_coacd(mesh: trimesh.Trimesh, params: DecompositionParams) -> list[trimesh.Trimesh]:
    """CoACD with settings tuned for speed on small household objects."""
    import coacd

    coacd.set_log_level("error")
    result = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int32)),
        threshold=params.threshold,
        max_convex_hull=params.max_parts,
        preprocess_mode="off" if is_solid(mesh) else "on",
        preprocess_resolution=40,
        resolution=1000,
        mcts_nodes=10,
        mcts_iterations=60,
        mcts_max_depth=2,
        seed=params.seed,
    )
    return [trimesh.Trimesh(v, f, process=True) for v, f in result if len(f) >= 4]


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence C-level writes to file descriptor 1 for the duration of the block."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _run_vhacd(mesh: trimesh.Trimesh, params: DecompositionParams) -> list[trimesh.Trimesh]:
    """PyBullet's built-in V-HACD (no connection needed); parts read back from its .obj."""
    import pybullet

    with tempfile.TemporaryDirectory(prefix="gpnet_vhacd_") as tmp:
        src, dst, log = (os.path.join(tmp, n) for n in ("in.obj", "out.obj", "log.txt"))
        export_obj(mesh, Path(src))
        with _quiet_stdout():  # V-HACD prints its whole parameter list to fd 1
            pybullet.vhacd(src, dst, log, resolution=100000, maxNumVerticesPerCH=64)
        if not os.path.isfile(dst):
            return []
        loaded = trimesh.load(dst, split_object=True, group_material=False, process=True)
    if isinstance(loaded, trimesh.Scene):
        pieces = list(loaded.geometry.values())
    else:
        pieces = list(loaded.split(only_watertight=False))
    return [p for p in pieces if len(p.faces) >= 4]
