"""Small mesh helpers shared by the generator, the loaders and the decomposition.

All meshes are :class:`trimesh.Trimesh` in metres; no frame changes happen here unless
a function says so.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from gpnet_ros.core.atomic_io import atomic_write_text

#: Mesh file suffixes the loaders accept (lower case).
MESH_SUFFIXES: tuple[str, ...] = (".obj", ".stl", ".ply")


def export_obj(mesh: trimesh.Trimesh, path: Path) -> Path:
    """Write ``mesh`` as a Wavefront .obj (positions and faces only) atomically.

    The file is written to a temporary name in the same folder and moved into place
    with ``os.replace``, so readers never see half a file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = trimesh.exchange.obj.export_obj(
        mesh,
        include_normals=False,
        include_color=False,
        include_texture=False,
        digits=9,
        header="gpnet_ros",
    )
    return atomic_write_text(path, text)


def load_trimesh(path: Path) -> trimesh.Trimesh:
    """Load a mesh file as one :class:`trimesh.Trimesh` (a scene's geometries concatenated).

    Vertices are not merged (see :func:`repair`), so separate bodies stay separate.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: unsupported suffix, unreadable file, or a mesh without faces.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file not found: {path}")
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise ValueError(
            f"unsupported mesh file {path}: suffix {path.suffix!r}, "
            f"expected one of {MESH_SUFFIXES}"
        )
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for broken files
        raise ValueError(f"cannot read mesh file {path}: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ValueError(f"mesh file {path} holds no triangles")
    if not np.all(np.isfinite(loaded.vertices)):
        raise ValueError(f"mesh file {path} has vertices that are not finite numbers (NaN or inf)")
    return loaded


def repair(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Return a cleaned copy with consistent outward winding.

    A closed mesh is only re-oriented: merging its vertices could glue touching bodies
    together and removing "degenerate" faces could open tiny convex pieces. An open one
    gets its vertices merged (ignoring UV/normal seams), loses degenerate and duplicate
    faces and gets its small holes filled.
    """
    m = mesh.copy()
    if not m.is_watertight:  # e.g. an .obj whose vertices are split at UV seams
        m.merge_vertices(merge_tex=True, merge_norm=True)
    if not m.is_watertight:
        m.update_faces(m.nondegenerate_faces())
        m.update_faces(m.unique_faces())
        m.remove_unreferenced_vertices()
        trimesh.repair.fill_holes(m)
    trimesh.repair.fix_normals(m)
    return m


def is_solid(mesh: trimesh.Trimesh) -> bool:
    """True when the mesh encloses a volume (watertight, consistently wound, positive volume)."""
    return bool(mesh.is_watertight and mesh.is_volume and mesh.volume > 0.0)


def is_convex_body(mesh: trimesh.Trimesh, rel_tol: float) -> bool:
    """True when ``mesh`` is a closed body whose volume is within ``rel_tol`` of its hull's."""
    if not mesh.is_watertight or len(mesh.faces) < 4:
        return False
    hull_volume = mesh.convex_hull.volume
    if hull_volume <= 0.0:
        return False
    return abs(hull_volume - abs(mesh.volume)) <= rel_tol * hull_volume


def union(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Boolean union of closed meshes with the manifold3d engine; the result is watertight."""
    if len(meshes) == 1:
        return meshes[0].copy()
    return trimesh.boolean.union(meshes, engine="manifold")


def extents_of(mesh: trimesh.Trimesh) -> tuple[float, float, float]:
    """Axis-aligned bounding-box side lengths (x, y, z) in the mesh's frame, metres."""
    e = np.asarray(mesh.extents, dtype=float)
    return (float(e[0]), float(e[1]), float(e[2]))
