"""Objects from user files: triangle meshes (.obj/.stl/.ply) and single-link URDFs.

Every loader returns an :class:`~gpnet_ros.objects.model.ObjectModel` in the MODEL FRAME
(metres, origin at the centre of mass of the solid mesh, uniform density) and writes
into ``out_dir``::

    <name>.obj                    the object's mesh, model frame
    <name>_collision.obj          (URDF only) the URDF's collision geometry, model frame
    <name>.json                   the ObjectModel
    collision/<key>/part_NNN.obj  convex parts (decomposition.convex_parts)

Mass properties need a closed surface. The mesh is repaired first (merged vertices,
filled holes, consistent winding); several closed bodies are fused by a boolean union;
if it is still open, its convex hull gives the centre of mass (a warning says so) while
the repaired mesh itself is kept for rendering and collision decomposition.
"""

from __future__ import annotations

import re
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import trimesh

from .decomposition import DecompositionParams, convex_parts
from .meshio import MESH_SUFFIXES, export_obj, extents_of, is_solid, load_trimesh, repair, union
from .model import USER_CATEGORY, ObjectModel, read_object, write_object
from .procedural import MAX_SIDE, size_rule_scale_range

#: Friction used when a URDF gives no lateral_friction.
DEFAULT_FRICTION = 0.5
#: Mass (kg) used when a URDF gives no inertial mass.
DEFAULT_MASS = 0.2


def safe_name(text: str) -> str:
    """A filesystem-safe object name: letters, digits, '_', '-' and '.' only."""
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("._")
    return name or "object"


def closed_surface(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, trimesh.Trimesh] | None:
    """For an already repaired mesh: ``(surface, solid)`` or None when it is open.

    ``surface`` is the mesh to store, ``solid`` the one for mass properties. Several
    closed bodies (e.g. overlapping convex pieces) are fused by a boolean union so that
    overlaps are not counted twice; the fused surface is stored only when it survives
    vertex merging (what loaders do) still closed, else the bodies are stored as they are.
    """
    if not mesh.is_watertight:
        return None
    bodies = mesh.split(only_watertight=False)
    if len(bodies) > 1 and all(is_solid(b) for b in bodies):
        fused = union(list(bodies))
        if is_solid(fused):
            merged = fused.copy()
            merged.merge_vertices()
            return (merged, merged) if is_solid(merged) else (mesh, fused)
    if is_solid(mesh):
        return mesh, mesh
    return None


def _finish(
    mesh: trimesh.Trimesh,
    solid: trimesh.Trimesh,
    collision: trimesh.Trimesh | None,
    out_dir: Path,
    name: str,
    mass: float,
    friction: float,
    source: str,
    decomposition: DecompositionParams | None,
    category: str = USER_CATEGORY,
) -> ObjectModel:
    """Move everything into the model frame (solid's centre of mass at the origin), write
    the files and the JSON, and return the model."""
    offset = -np.asarray(solid.center_mass, dtype=float)
    mesh = mesh.copy()
    mesh.apply_translation(offset)
    mesh_path = export_obj(mesh, out_dir / f"{name}.obj")
    if collision is None:
        collision_path = mesh_path
    else:
        collision = collision.copy()
        collision.apply_translation(offset)
        collision_path = export_obj(collision, out_dir / f"{name}_collision.obj")
    parts = convex_parts(collision_path, out_dir / "collision", decomposition)
    model = ObjectModel(
        name=name,
        category=category,
        mesh_path=mesh_path,
        collision_paths=parts,
        mass=float(mass),
        friction=float(friction),
        extents=extents_of(mesh),
        seed=-1,
        source=source,
    )
    write_object(model, out_dir)
    return model


def _check_size(mesh: trimesh.Trimesh, path: Path) -> None:
    longest = float(np.max(mesh.extents))
    if longest > 1.0:
        warnings.warn(
            f"{path}: object is {longest:.3g} m long; if the file is in millimetres, "
            "pass scale=0.001",
            stacklevel=3,
        )


def load_mesh_object(
    path: Path,
    out_dir: Path,
    scale: float = 1.0,
    mass: float = DEFAULT_MASS,
    friction: float = 0.5,
    normalise: bool = False,
    name: str | None = None,
    decomposition: DecompositionParams | None = None,
) -> ObjectModel:
    """Load a user mesh (.obj, .stl, .ply) as an object.

    Args:
        path: mesh file; its units times ``scale`` must be metres.
        out_dir: output folder (see module docstring).
        scale: uniform factor from file units to metres.
        mass: kilograms.
        friction: static friction coefficient.
        normalise: rescale to the paper's size rule (longest side < 0.150 m, shortest
            > 0.060 m), using the middle of the allowed scale interval; when the aspect
            is too large for both, the longest side is fitted and a warning given.
        name: object name; default: the file's stem.
        decomposition: convex decomposition settings (default: DecompositionParams()).

    Raises:
        FileNotFoundError: no such file.
        ValueError: unsupported suffix, unreadable file or no triangles; bad arguments.
    """
    path = Path(path)
    if scale <= 0 or mass <= 0 or friction < 0:
        raise ValueError(f"{path}: need scale > 0, mass > 0, friction >= 0")
    mesh = repair(load_trimesh(path))
    mesh.apply_scale(scale)
    if normalise:
        lo, hi = size_rule_scale_range(mesh.extents)
        if lo <= hi:
            factor = 0.5 * (lo + hi)
        else:
            factor = hi
            warnings.warn(
                f"{path}: aspect too large for the size rule; only the longest side is "
                f"fitted (< {MAX_SIDE} m)",
                stacklevel=2,
            )
        mesh.apply_scale(factor)
    _check_size(mesh, path)
    closed = closed_surface(mesh)
    if closed is None:
        warnings.warn(
            f"{path}: mesh is not watertight even after repair; its convex hull is used "
            "for the centre of mass",
            stacklevel=2,
        )
        solid = mesh.convex_hull
    else:
        mesh, solid = closed
    return _finish(
        mesh, solid, None, Path(out_dir), safe_name(name or path.stem), mass, friction,
        str(path.resolve()), decomposition,
    )


# ----------------------------------------------------------------------------- URDF


def _floats(text: str | None, n: int, default: float, where: str) -> np.ndarray:
    if text is None or not text.strip():
        return np.full(n, default, dtype=float)
    values = [float(v) for v in text.split()]
    if len(values) == 1 and n > 1:
        values = values * n
    if len(values) != n:
        raise ValueError(f"{where}: expected {n} numbers, got {text!r}")
    return np.asarray(values, dtype=float)


def _origin_matrix(element: ET.Element, where: str) -> np.ndarray:
    """4x4 transform of a URDF ``<origin xyz rpy>`` (rpy: fixed-axis roll, pitch, yaw)."""
    origin = element.find("origin")
    if origin is None:
        return np.eye(4)
    xyz = _floats(origin.get("xyz"), 3, 0.0, where)
    rpy = _floats(origin.get("rpy"), 3, 0.0, where)
    matrix = trimesh.transformations.euler_matrix(*rpy, axes="sxyz")
    matrix[:3, 3] = xyz
    return matrix


def _resolve_filename(filename: str, urdf_path: Path) -> Path:
    """A mesh path from a URDF: relative to the URDF's folder, ``file://`` or
    ``package://<pkg>/<rest>`` (searched as ``<pkg>/<rest>`` in the URDF's ancestors)."""
    if filename.startswith("file://"):
        return Path(filename[len("file://"):])
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        for folder in [urdf_path.parent, *urdf_path.parent.parents]:
            for candidate in (folder / rest, folder / rest.split("/", 1)[-1]):
                if candidate.is_file():
                    return candidate
        raise FileNotFoundError(f"{urdf_path}: cannot resolve mesh {filename!r}")
    p = Path(filename)
    return p if p.is_absolute() else urdf_path.parent / p


def _geometry_mesh(element: ET.Element, urdf_path: Path) -> trimesh.Trimesh | None:
    """The geometry of a ``<visual>`` or ``<collision>`` in the link frame (metres)."""
    geometry = element.find("geometry")
    if geometry is None or len(geometry) == 0:
        return None
    shape = geometry[0]
    where = f"{urdf_path} <{element.tag}>"
    if shape.tag == "mesh":
        filename = shape.get("filename")
        if not filename:
            raise ValueError(f"{where}: <mesh> without filename")
        mesh = load_trimesh(_resolve_filename(filename, urdf_path))
        mesh.apply_scale(_floats(shape.get("scale"), 3, 1.0, where))
    elif shape.tag == "box":
        mesh = trimesh.creation.box(extents=_floats(shape.get("size"), 3, 0.0, where))
    elif shape.tag == "cylinder":
        mesh = trimesh.creation.cylinder(
            radius=float(shape.get("radius", 0)), height=float(shape.get("length", 0))
        )
    elif shape.tag == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=float(shape.get("radius", 0)))
    else:
        raise ValueError(f"{where}: unsupported geometry <{shape.tag}>")
    mesh.apply_transform(_origin_matrix(element, where))
    return mesh


def _link_geometry(link: ET.Element, tag: str, urdf_path: Path) -> trimesh.Trimesh | None:
    meshes = [m for e in link.findall(tag) if (m := _geometry_mesh(e, urdf_path)) is not None]
    if not meshes:
        return None
    return meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)


def load_urdf_object(
    path: Path,
    out_dir: Path,
    name: str | None = None,
    decomposition: DecompositionParams | None = None,
    category: str = USER_CATEGORY,
) -> ObjectModel:
    """Load a single-link URDF (e.g. pybullet_data's ``objects/mug.urdf``) as an object.

    Reads the visual and collision geometry (meshes relative to the URDF, with their
    ``scale``; box, cylinder and sphere primitives) placed by their ``<origin>``, the
    inertial mass and ``<contact><lateral_friction>``. The object mesh is the visual
    geometry when it is closed after repair, else the collision geometry when that is,
    else the visual one (convex hull for the centre of mass). A collision mesh that is
    already a set of convex bodies (a V-HACD output) is reused as the parts.

    ``name`` defaults to the file's stem; ``decomposition`` as for
    :func:`load_mesh_object`; ``category`` is the model's (default ``"user"``). The URDF's
    inertial origin is ignored: the model frame's origin is the mesh's geometric centre of mass.

    Raises:
        FileNotFoundError: the URDF or one of its meshes is missing.
        ValueError: not a URDF, more than one link with geometry, no geometry.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"URDF file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"{path} is not valid XML: {exc}") from exc
    if root.tag != "robot":
        raise ValueError(f"{path}: root element is <{root.tag}>, expected <robot>")
    links = [
        link for link in root.findall("link")
        if link.find("visual") is not None or link.find("collision") is not None
    ]
    if len(links) != 1:
        raise ValueError(
            f"{path}: {len(links)} links with geometry; only single-link URDFs are supported"
        )
    link = links[0]
    visual = _link_geometry(link, "visual", path)
    collision = _link_geometry(link, "collision", path)
    if visual is None and collision is None:
        raise ValueError(f"{path}: link has no geometry")
    visual = repair(visual if visual is not None else collision)
    collision = repair(collision) if collision is not None else visual

    mass_el = link.find("inertial/mass")
    mass = float(mass_el.get("value")) if mass_el is not None else DEFAULT_MASS
    friction_el = link.find("contact/lateral_friction")
    friction = float(friction_el.get("value")) if friction_el is not None else DEFAULT_FRICTION
    if mass <= 0:
        raise ValueError(f"{path}: inertial mass must be positive, got {mass}")

    _check_size(visual, path)
    closed = closed_surface(visual) or closed_surface(collision)
    if closed is None:
        warnings.warn(
            f"{path}: neither visual nor collision geometry is closed; the visual "
            "mesh's convex hull is used for the centre of mass",
            stacklevel=2,
        )
        mesh, solid = visual, visual.convex_hull
    else:
        mesh, solid = closed
    return _finish(
        mesh, solid, collision, Path(out_dir), safe_name(name or path.stem), mass, friction,
        str(path.resolve()), decomposition, category,
    )


def load_object(path: Path, out_dir: Path, **kwargs: object) -> ObjectModel:
    """Load an object from ``.urdf``, a mesh (``.obj``, ``.stl``, ``.ply``) or an object
    ``.json`` written by :func:`~gpnet_ros.objects.model.write_object`.

    ``kwargs`` go to :func:`load_mesh_object` / :func:`load_urdf_object`; a ``.json`` is
    read as it is (``out_dir`` unused).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"object file not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".urdf":
        return load_urdf_object(path, out_dir, **kwargs)  # type: ignore[arg-type]
    if suffix in MESH_SUFFIXES:
        return load_mesh_object(path, out_dir, **kwargs)  # type: ignore[arg-type]
    if suffix == ".json":
        return read_object(path)
    raise ValueError(
        f"unsupported object file {path}: suffix {path.suffix!r}; expected .urdf, .json "
        f"or one of {MESH_SUFFIXES}"
    )


def parse_object_spec(spec: str) -> tuple[str, int, str]:
    """(category, seed, path) of an object given as ``category:seed`` (procedural), a mesh/URDF
    path, or ``pybullet_data/<relative path>`` (the models inside pybullet_data)."""
    if spec.startswith("pybullet_data/"):
        import pybullet_data

        return "", 0, str(Path(pybullet_data.getDataPath()) / spec.split("/", 1)[1])
    if ":" in spec and not Path(spec).exists():
        category, seed = spec.split(":", 1)
        return category, int(seed), ""
    return "", 0, spec


def load_object_spec(category: str, seed: int, path: str, cache_dir: Path):
    """The ObjectModel of a parsed object spec (see :func:`parse_object_spec`): ``path`` set ->
    that mesh/URDF file, else the procedural ``category`` with ``seed``. Raises
    FileNotFoundError / ValueError with the reason."""
    from gpnet_ros.objects.model import CATEGORIES
    from gpnet_ros.objects.procedural import generate_object

    if path:
        if not Path(path).is_file():
            raise FileNotFoundError(f"no such object file: {path}")
        return load_object(Path(path), Path(cache_dir))
    if category not in CATEGORIES:
        raise ValueError(f"unknown category '{category}'; one of {sorted(CATEGORIES)}")
    return generate_object(category, seed, Path(cache_dir))
