"""Splitting touching objects that one DBSCAN cluster holds, at concave creases.

Where two objects touch, their surfaces meet in a concave crease: the normals on its two sides
turn towards each other. A single object's surface is convex at its edges (a box's normals
turn away from each other) and only gently concave inside (a bowl: a few degrees between
neighbouring points). So, inside each cluster, the neighbour graph of the points (within
``radius``) keeps every edge except the sharply concave ones (normals turned towards each other
by more than ``max_concave_deg``: the locally convex connectivity test of LCCP, Stein et al.,
CVPR 2014, on points instead of supervoxels), and its connected components are the segments.

Fragments that this leaves too small to be an object (fewer than ``min_points``, or than
``min_share`` of the cluster: a mug's handle cut off at its concave joints) are joined again to
the segment they share the most graph edges with (all edges counted). A cluster whose parts
cannot be told apart this way stays one object; ``suspect`` then says whether it is wider than
one graspable object should be (``max_footprint``), for a warning.

Normals: estimated from the neighbours (Open3D, k = ``normal_neighbours``) and turned towards
``viewpoint`` (the sensor). A normal seen nearly edge-on from there (|cos| < ``min_facing``)
has no sure sign: its sharp edges are cut, convex or not (a depth camera sees few points on
such faces; the fragments they leave are joined back). segment_tabletop splits clouds in a
camera frame only (the sensor at the origin): in a frame on the table no viewpoint is known.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class SplitConfig:
    radius: float = 0.008
    max_concave_deg: float = 10.0
    min_points: int = 30
    min_share: float = 0.08
    normal_neighbours: int = 20
    min_facing: float = 0.2
    max_footprint: float = 0.16


def normals_towards(points: np.ndarray, viewpoint: np.ndarray, k: int) -> np.ndarray:
    """(N, 3) unit normals of ``points`` (N, 3), each turned to face ``viewpoint`` (3,)."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=float)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(k))
    n = np.asarray(pcd.normals)
    flip = np.einsum("ij,ij->i", n, np.asarray(viewpoint, dtype=float) - points) < 0
    n[flip] *= -1
    return n


def split_cluster(points: np.ndarray, normals: np.ndarray, viewpoint: np.ndarray,
                  config: SplitConfig | None = None) -> np.ndarray:
    """(N,) segment labels 0.. of one cluster's ``points`` (N, 3) with ``normals`` (N, 3, facing
    ``viewpoint``): components of the graph without sharply concave edges, small fragments
    joined back."""
    config = config or SplitConfig()
    n = len(points)
    view = np.asarray(viewpoint, dtype=float) - points
    facing = np.abs(np.einsum("ij,ij->i", normals, view)) / np.maximum(np.linalg.norm(view, axis=1), 1e-12)
    if n < 2 * config.min_points:
        return np.zeros(n, dtype=int)
    pairs = cKDTree(points).query_pairs(config.radius, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros(n, dtype=int)
    i, j = pairs[:, 0], pairs[:, 1]
    d = points[i] - points[j]
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    cos = np.clip(np.einsum("ij,ij->i", normals[i], normals[j]), -1.0, 1.0)
    concave = np.einsum("ij,ij->i", normals[i] - normals[j], d) < 0      # normals turned towards each other
    # a normal seen edge-on has no sure side (its sign is a guess): such an edge is cut when the
    # normals differ sharply, convex or not (few points lie on faces seen edge-on)
    sure = np.minimum(facing[i], facing[j]) >= config.min_facing
    cut = (concave | ~sure) & (cos < np.cos(np.radians(config.max_concave_deg)))
    keep = ~cut
    graph = coo_matrix((np.ones(int(keep.sum())), (i[keep], j[keep])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return _join_fragments(labels, i, j, max(config.min_points, int(config.min_share * n)))


def _join_fragments(labels: np.ndarray, i: np.ndarray, j: np.ndarray, min_size: int) -> np.ndarray:
    """Labels with every segment smaller than ``min_size`` joined to the neighbour it shares the
    most edges with (smallest first), renumbered 0.. by size."""
    labels = labels.copy()
    while True:
        ids, sizes = np.unique(labels, return_counts=True)
        small = ids[sizes < min_size]
        if len(ids) <= 1 or len(small) == 0:
            break
        s = small[np.argmin(sizes[np.isin(ids, small)])]
        a, b = labels[i], labels[j]
        other = np.concatenate([b[a == s], a[b == s]])
        other = other[other != s]
        if len(other) == 0:       # isolated from the rest: joined to the largest segment
            target = ids[np.argmax(sizes)]
        else:
            vals, counts = np.unique(other, return_counts=True)
            target = vals[np.argmax(counts)]
        labels[labels == s] = target
    ids, sizes = np.unique(labels, return_counts=True)
    rank = {old: new for new, old in enumerate(ids[np.argsort(-sizes, kind="stable")])}
    return np.array([rank[v] for v in labels], dtype=int)


def suspect(points: np.ndarray, plane: np.ndarray, config: SplitConfig | None = None) -> bool:
    """True when ``points`` (one object) spread wider along the table than one graspable object
    should (``max_footprint``): probably several that could not be told apart."""
    config = config or SplitConfig()
    normal = np.asarray(plane[:3], dtype=float)
    flat = points - np.outer(points @ normal, normal)
    centred = flat - flat.mean(axis=0)
    extent = np.ptp(centred @ np.linalg.svd(centred, full_matrices=False)[2][:2].T, axis=0)
    return bool(extent.max() > config.max_footprint)
