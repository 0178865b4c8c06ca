"""Conversion between ``sensor_msgs/msg/PointCloud2`` and numpy arrays.

This is the single boundary module for point clouds: everything else in
``gpnet_ros`` works on plain ``numpy`` arrays.  It depends on numpy and the
ROS message types only (no ``sensor_msgs_py``, no ``ros2_numpy``).

Frames
------
Points returned by :func:`cloud_to_xyz` / :func:`cloud_to_arrays` are in the
frame named by ``msg.header.frame_id``; no transform is applied here.
:func:`xyz_to_cloud` stamps the given header verbatim, so the caller is
responsible for passing points expressed in ``header.frame_id``.

Layout handled when reading
---------------------------
* fields looked up by name, at any byte offset inside a point;
* any numeric :class:`~sensor_msgs.msg.PointField` datatype
  (INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64);
* ``point_step`` larger than the fields (padding between points);
* organised clouds (``height > 1``) whose ``row_step`` is larger than
  ``width * point_step`` (padding at the end of each row);
* ``is_bigendian`` True or False.

Decoding is vectorised: the byte buffer is viewed through
:func:`numpy.frombuffer` with a structured dtype whose ``itemsize`` is
``point_step``; there is no Python loop over points.
"""

from __future__ import annotations

import array
from typing import Iterable, Mapping

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

__all__ = [
    "CloudFormatError",
    "cloud_to_xyz",
    "cloud_to_arrays",
    "xyz_to_cloud",
    "POINTFIELD_DTYPES",
]

#: PointField datatype code -> numpy type string without byte order.
POINTFIELD_DTYPES: dict[int, str] = {
    PointField.INT8: "i1",
    PointField.UINT8: "u1",
    PointField.INT16: "i2",
    PointField.UINT16: "u2",
    PointField.INT32: "i4",
    PointField.UINT32: "u4",
    PointField.FLOAT32: "f4",
    PointField.FLOAT64: "f8",
}

_XYZ = ("x", "y", "z")


class CloudFormatError(ValueError):
    """A PointCloud2 message whose layout cannot be decoded.

    Raised for: a missing ``x``/``y``/``z`` field (or a requested extra
    field), ``count != 1`` on ``x``/``y``/``z``, an unknown datatype code,
    duplicate field names, a field that ends beyond ``point_step``,
    ``row_step < width * point_step``, or ``len(data) != height * row_step``.
    """


# ---------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------

def _field_table(msg: PointCloud2) -> dict[str, PointField]:
    table: dict[str, PointField] = {}
    for f in msg.fields:
        if f.name in table:
            raise CloudFormatError(
                f"PointCloud2 has duplicate field name {f.name!r}")
        table[f.name] = f
    return table


def _field_dtype(f: PointField, byteorder: str) -> np.dtype:
    """numpy dtype (with byte order, subarray if count > 1) of one field."""
    code = POINTFIELD_DTYPES.get(int(f.datatype))
    if code is None:
        raise CloudFormatError(
            f"PointCloud2 field {f.name!r} has unknown datatype code "
            f"{int(f.datatype)} (expected one of "
            f"{sorted(POINTFIELD_DTYPES)})")
    base = np.dtype(byteorder + code)
    count = int(f.count)
    if count < 1:
        raise CloudFormatError(
            f"PointCloud2 field {f.name!r} has count={count}; must be >= 1")
    return base if count == 1 else np.dtype((base, (count,)))


def _structured_view(msg: PointCloud2, names: Iterable[str]) -> np.ndarray:
    """Zero-copy structured view of the cloud, shape (height, width).

    Only the fields in ``names`` are part of the dtype; every other byte of
    each point is skipped via ``itemsize = point_step`` and every byte of row
    padding via slicing the rows to ``width * point_step`` bytes.
    """
    table = _field_table(msg)
    names = list(names)
    missing = [n for n in names if n not in table]
    if missing:
        have = [f.name for f in msg.fields]
        raise CloudFormatError(
            f"PointCloud2 is missing field(s) {missing}; it has {have}")
    for n in _XYZ:
        if n in names and int(table[n].count) != 1:
            raise CloudFormatError(
                f"PointCloud2 field {n!r} must have count=1, "
                f"got count={int(table[n].count)}")

    byteorder = ">" if msg.is_bigendian else "<"
    height, width = int(msg.height), int(msg.width)
    point_step, row_step = int(msg.point_step), int(msg.row_step)

    formats = []
    offsets = []
    for n in names:
        f = table[n]
        dt = _field_dtype(f, byteorder)
        off = int(f.offset)
        if off < 0 or off + dt.itemsize > point_step:
            raise CloudFormatError(
                f"PointCloud2 field {n!r} spans bytes [{off}, "
                f"{off + dt.itemsize}) but point_step is {point_step}")
        formats.append(dt)
        offsets.append(off)

    struct = np.dtype({"names": names, "formats": formats,
                       "offsets": offsets, "itemsize": max(point_step, 1)})

    if height == 0 or width == 0:
        return np.zeros((height, width), dtype=struct)

    if row_step < width * point_step:
        raise CloudFormatError(
            f"PointCloud2 row_step={row_step} is smaller than "
            f"width*point_step={width}*{point_step}={width * point_step}")
    nbytes = len(msg.data)
    if nbytes != height * row_step:
        raise CloudFormatError(
            f"PointCloud2 data has {nbytes} bytes, expected "
            f"height*row_step={height}*{row_step}={height * row_step}")

    if row_step == width * point_step:
        return np.frombuffer(msg.data, dtype=struct).reshape(height, width)
    raw = np.frombuffer(msg.data, dtype=np.uint8)
    rows = raw.reshape(height, row_step)[:, : width * point_step]
    # Last axis is contiguous, so numpy can reinterpret each row in place.
    return rows.view(struct)


def _finite_mask(view: np.ndarray) -> np.ndarray:
    """(height*width,) bool: all of x, y, z finite."""
    flat = view.reshape(-1)
    mask = np.ones(flat.shape[0], dtype=bool)
    for n in _XYZ:
        col = flat[n]
        if col.dtype.kind == "f":
            mask &= np.isfinite(col)
    return mask


def _empty_without_fields(msg: PointCloud2) -> bool:
    return int(msg.height) * int(msg.width) == 0 and len(msg.fields) == 0


def cloud_to_xyz(msg: PointCloud2, drop_nan: bool = True) -> np.ndarray:
    """Read the ``x``, ``y``, ``z`` fields of a PointCloud2.

    Parameters
    ----------
    msg:
        ``sensor_msgs/msg/PointCloud2``.  ``x``, ``y``, ``z`` must exist with
        ``count == 1`` and any numeric datatype; other fields are ignored.
    drop_nan:
        If True, drop every point where any of x, y, z is NaN or +-inf.
        If False keep them (as NaN/inf).

    Returns
    -------
    np.ndarray
        ``(N, 3)`` float64, C-contiguous, a fresh copy (independent of
        ``msg.data``).  Points are in ``msg.header.frame_id``.  With
        ``drop_nan=False``, ``N == height * width`` in row-major order
        (point ``(r, c)`` of an organised cloud is row ``r * width + c``).
        An empty cloud (``height`` or ``width`` zero) gives ``(0, 3)``.

    Raises
    ------
    CloudFormatError
        If the layout is invalid (see the class docstring).
    """
    if _empty_without_fields(msg):
        return np.zeros((0, 3), dtype=np.float64)
    view = _structured_view(msg, _XYZ).reshape(-1)
    out = np.empty((view.shape[0], 3), dtype=np.float64)
    for i, n in enumerate(_XYZ):
        out[:, i] = view[n]
    if drop_nan:
        out = out[np.isfinite(out).all(axis=1)]
    return out


def cloud_to_arrays(msg: PointCloud2, fields: Iterable[str] | None = None,
                    drop_nan: bool = True) -> dict[str, np.ndarray]:
    """Read several fields of a PointCloud2 as separate arrays.

    Parameters
    ----------
    msg:
        ``sensor_msgs/msg/PointCloud2``; must contain ``x``, ``y``, ``z``
        (``count == 1``) because the validity mask is computed from them.
    fields:
        Names to return (e.g. ``["rgb", "intensity"]``).  ``None`` returns
        every field in ``msg.fields``.  ``x``/``y``/``z`` are only returned
        if requested (or if ``fields`` is None).
    drop_nan:
        If True, drop points where any of x, y, z is non-finite; the same
        mask is applied to every returned array so they stay aligned with
        :func:`cloud_to_xyz` called with the same ``drop_nan``.

    Returns
    -------
    dict[str, np.ndarray]
        ``name -> (N,)`` array (``(N, count)`` when the field's count > 1)
        with the field's own numeric type in native byte order (no
        conversion to float: a packed float32 ``rgb`` keeps its bits, use
        ``arr.view(np.uint32)`` to unpack).  ``N`` as in
        :func:`cloud_to_xyz`.  Values belong to points in
        ``msg.header.frame_id``.

    Raises
    ------
    CloudFormatError
        If x/y/z or a requested field is missing, or the layout is invalid.
    """
    if fields is None:
        names = [f.name for f in msg.fields]
    else:
        names = list(fields)
    if _empty_without_fields(msg) and fields is None:
        return {}
    all_names = list(dict.fromkeys(list(_XYZ) + names))
    view = _structured_view(msg, all_names).reshape(-1)
    mask = _finite_mask(view) if drop_nan else None
    out: dict[str, np.ndarray] = {}
    for n in names:
        col = view[n]
        native = col.dtype.base.newbyteorder("=")
        arr = np.array(col, dtype=native, copy=True)  # detach from msg.data
        if mask is not None:
            arr = arr[mask]
        out[n] = arr
    return out


# ---------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------

_NP_TO_POINTFIELD = {
    np.dtype(np.float32): PointField.FLOAT32,
    np.dtype(np.float64): PointField.FLOAT64,
}


def xyz_to_cloud(points: np.ndarray, header,
                 extra_fields: Mapping[str, np.ndarray] | None = None,
                 dtype=np.float32,
                 organised_shape: tuple[int, int] | None = None
                 ) -> PointCloud2:
    """Build a dense little-endian PointCloud2 from an ``(N, 3)`` array.

    Parameters
    ----------
    points:
        ``(N, 3)`` array-like of x, y, z, expressed in ``header.frame_id``.
    header:
        ``std_msgs/msg/Header`` stored as-is in the message.
    extra_fields:
        Optional ``name -> (N,)`` arrays appended after x, y, z in insertion
        order.  A ``uint32`` array is written as ``PointField.UINT32``
        (e.g. packed rgb); anything else is cast to ``FLOAT32``.
    dtype:
        ``np.float32`` (default) or ``np.float64`` for x, y, z.
    organised_shape:
        ``(height, width)`` with ``height * width == N``; points are laid out
        row-major.  Default ``(1, N)``.

    Returns
    -------
    PointCloud2
        Fields ``x, y, z`` at offsets ``0, s, 2s`` (``s`` = 4 or 8), extras
        packed after them with 4 bytes each; ``point_step`` = sum of field
        sizes, ``row_step = width * point_step`` (no padding),
        ``is_bigendian=False``, ``is_dense`` = all x, y, z finite.

    Raises
    ------
    ValueError
        On a bad shape, dtype, organised_shape or extra-field name/length.
    """
    pts = np.asarray(points)
    if pts.size == 0:
        pts = pts.reshape(0, 3)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    n = pts.shape[0]

    xyz_dtype = np.dtype(dtype)
    if xyz_dtype not in _NP_TO_POINTFIELD:
        raise ValueError(
            f"dtype must be float32 or float64, got {xyz_dtype}")
    xyz_code = _NP_TO_POINTFIELD[xyz_dtype]

    if organised_shape is None:
        height, width = 1, n
    else:
        height, width = (int(v) for v in organised_shape)
        if height < 0 or width < 0 or height * width != n:
            raise ValueError(
                f"organised_shape {organised_shape} does not match N={n}")

    extras: list[tuple[str, np.ndarray, int]] = []
    for name, values in (extra_fields or {}).items():
        if name in _XYZ:
            raise ValueError(f"extra field name {name!r} clashes with xyz")
        arr = np.asarray(values)
        if arr.shape != (n,):
            raise ValueError(
                f"extra field {name!r} must have shape ({n},), "
                f"got {arr.shape}")
        if arr.dtype == np.uint32:
            extras.append((name, arr.astype("<u4", copy=False),
                           PointField.UINT32))
        else:
            extras.append((name, arr.astype("<f4"), PointField.FLOAT32))

    s = xyz_dtype.itemsize
    le_xyz = xyz_dtype.newbyteorder("<")
    names = list(_XYZ)
    formats: list[np.dtype] = [le_xyz] * 3
    offsets = [0, s, 2 * s]
    msg_fields = [PointField(name=nm, offset=off, datatype=xyz_code, count=1)
                  for nm, off in zip(_XYZ, offsets, strict=True)]
    off = 3 * s
    for name, arr, code in extras:
        names.append(name)
        formats.append(arr.dtype)
        offsets.append(off)
        msg_fields.append(
            PointField(name=name, offset=off, datatype=code, count=1))
        off += 4
    point_step = off

    struct = np.dtype({"names": names, "formats": formats,
                       "offsets": offsets, "itemsize": point_step})
    buf = np.zeros(n, dtype=struct)
    for i, nm in enumerate(_XYZ):
        buf[nm] = pts[:, i]
    for name, arr, _ in extras:
        buf[name] = arr

    msg = PointCloud2()
    msg.header = header
    msg.height = height
    msg.width = width
    msg.fields = msg_fields
    msg.is_bigendian = False
    msg.point_step = point_step
    msg.row_step = width * point_step
    data = array.array("B")
    data.frombytes(buf.tobytes())
    msg.data = data
    # Checked on the stored values: a float64 input may overflow to inf
    # when written as float32.
    msg.is_dense = bool(all(np.isfinite(buf[nm]).all() for nm in _XYZ))
    return msg
