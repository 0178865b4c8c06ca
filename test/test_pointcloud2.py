"""Tests for gpnet_ros.ros.pointcloud2 against real sensor_msgs messages.

Most inputs are built by hand with ``struct`` / explicit numpy byte layouts so
the reader is not only checked against our own writer.
"""

import array
import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from gpnet_ros.ros.pointcloud2 import (
    CloudFormatError,
    cloud_to_arrays,
    cloud_to_xyz,
    xyz_to_cloud,
)

F32 = PointField.FLOAT32
F64 = PointField.FLOAT64


def field(name, offset, datatype=F32, count=1):
    return PointField(name=name, offset=offset, datatype=datatype, count=count)


def make_cloud(fields, data: bytes, width, height=1, point_step=None,
               row_step=None, is_bigendian=False, frame_id="camera_link"):
    msg = PointCloud2()
    msg.header = Header(frame_id=frame_id)
    msg.height = height
    msg.width = width
    msg.fields = fields
    msg.is_bigendian = is_bigendian
    msg.point_step = point_step
    msg.row_step = row_step if row_step is not None else width * point_step
    buf = array.array("B")
    buf.frombytes(bytes(data))
    msg.data = buf
    msg.is_dense = False
    return msg


def wire(msg):
    """Serialise to CDR bytes and back."""
    raw = serialize_message(msg)
    assert isinstance(raw, bytes) and len(raw) > len(msg.data)
    return deserialize_message(raw, PointCloud2)


XYZ3 = [(0.5, -1.25, 2.0), (3.0, 4.5, -0.75), (-8.0, 0.125, 16.0)]


# --------------------------------------------------------------------------
# reading hand-built clouds
# --------------------------------------------------------------------------

def test_float32_packed_by_struct():
    data = b"".join(struct.pack("<fff", *p) for p in XYZ3)
    msg = make_cloud([field("x", 0), field("y", 4), field("z", 8)], data,
                     width=3, point_step=12)
    xyz = cloud_to_xyz(msg)
    assert xyz.dtype == np.float64 and xyz.shape == (3, 3)
    np.testing.assert_array_equal(xyz, np.array(XYZ3))


def test_float64_packed_by_struct_survives_wire():
    pts = [(0.1, 0.2, 0.3), (1e-9, -123456.789, 42.0)]
    data = b"".join(struct.pack("<ddd", *p) for p in pts)
    msg = make_cloud([field("x", 0, F64), field("y", 8, F64),
                      field("z", 16, F64)], data, width=2, point_step=24)
    back = wire(msg)
    assert back.header.frame_id == "camera_link"
    np.testing.assert_array_equal(cloud_to_xyz(back), np.array(pts))


def test_offsets_padding_and_rgb_field():
    # PCL-style XYZRGB: x,y,z at 0/4/8, 4 pad bytes, rgb (float32) at 16,
    # then 12 bytes of padding -> point_step 32.  Padding filled with junk.
    rgbs = [0x00FF8040, 0x00010203, 0x00FFFFFF]
    chunks = []
    for (x, y, z), rgb in zip(XYZ3, rgbs, strict=True):
        rgb_f = struct.unpack("<f", struct.pack("<I", rgb))[0]
        chunks.append(struct.pack("<fff4sf12s", x, y, z, b"\xde\xad\xbe\xef",
                                  rgb_f, b"\xab" * 12))
    data = b"".join(chunks)
    assert len(data) == 3 * 32
    # Declare fields out of offset order on purpose.
    fields = [field("rgb", 16), field("z", 8), field("x", 0), field("y", 4)]
    msg = make_cloud(fields, data, width=3, point_step=32)
    msg = wire(msg)

    np.testing.assert_array_equal(cloud_to_xyz(msg), np.array(XYZ3))
    arrs = cloud_to_arrays(msg, ["rgb"])
    assert list(arrs) == ["rgb"]
    assert arrs["rgb"].dtype == np.float32 and arrs["rgb"].shape == (3,)
    np.testing.assert_array_equal(arrs["rgb"].view(np.uint32),
                                  np.array(rgbs, dtype=np.uint32))
    every = cloud_to_arrays(msg)
    assert set(every) == {"x", "y", "z", "rgb"}
    np.testing.assert_array_equal(every["y"],
                                  np.array([p[1] for p in XYZ3], np.float32))


def test_organised_cloud_with_row_padding():
    h, w, point_step = 4, 5, 16
    row_pad = 12
    row_step = w * point_step + row_pad
    data = bytearray()
    for r in range(h):
        for c in range(w):
            # x, y, z, intensity (uint16) + 2 pad bytes
            data += struct.pack("<fffH2s", r, c, 10 * r + c, 100 * r + c,
                                b"\x00\x00")
        data += b"\xff" * row_pad  # 0xffffffff is a NaN if misread as float
    assert len(data) == h * row_step
    fields = [field("x", 0), field("y", 4), field("z", 8),
              field("intensity", 12, PointField.UINT16)]
    msg = make_cloud(fields, data, width=w, height=h, point_step=point_step,
                     row_step=row_step)
    for m in (msg, wire(msg)):
        xyz = cloud_to_xyz(m, drop_nan=False)
        assert xyz.shape == (h * w, 3)
        rr, cc = np.divmod(np.arange(h * w), w)  # row-major order
        np.testing.assert_array_equal(
            xyz, np.stack([rr, cc, 10 * rr + cc], axis=1).astype(float))
        np.testing.assert_array_equal(cloud_to_xyz(m), xyz)  # no NaN here
        inten = cloud_to_arrays(m, ["intensity"])["intensity"]
        assert inten.dtype == np.uint16
        np.testing.assert_array_equal(inten, 100 * rr + cc)


def test_big_endian_by_byteswap():
    pts = np.array(XYZ3, dtype=np.float32)
    inten = np.array([1.5, 2.5, 3.5], dtype=np.float32)
    ring = np.array([1, 258, 65535], dtype=np.uint16)
    # layout: x y z intensity ring(uint16) pad(2) -> 20 bytes
    le = np.zeros(3, dtype=np.dtype({
        "names": ["x", "y", "z", "i", "ring"],
        "formats": ["<f4", "<f4", "<f4", "<f4", "<u2"],
        "offsets": [0, 4, 8, 12, 16], "itemsize": 20}))
    le["x"], le["y"], le["z"] = pts.T
    le["i"], le["ring"] = inten, ring
    # byteswap each field by hand: reverse bytes of every 4-/2-byte word.
    raw = bytearray(le.tobytes())
    for p in range(3):
        base = p * 20
        for off, size in ((0, 4), (4, 4), (8, 4), (12, 4), (16, 2)):
            a, b = base + off, base + off + size
            raw[a:b] = raw[a:b][::-1]
    assert struct.unpack_from(">f", raw, 0)[0] == 0.5
    assert struct.unpack_from(">H", raw, 20 + 16)[0] == 258
    fields = [field("x", 0), field("y", 4), field("z", 8),
              field("intensity", 12), field("ring", 16, PointField.UINT16)]
    msg = make_cloud(fields, raw, width=3, point_step=20, is_bigendian=True)
    msg = wire(msg)
    assert msg.is_bigendian
    np.testing.assert_array_equal(cloud_to_xyz(msg), pts.astype(np.float64))
    arrs = cloud_to_arrays(msg, ["intensity", "ring"])
    np.testing.assert_array_equal(arrs["intensity"], inten)
    np.testing.assert_array_equal(arrs["ring"], ring)
    assert arrs["ring"].dtype.isnative and arrs["intensity"].dtype.isnative

    # Same bytes read as little-endian must NOT give the right answer.
    msg.is_bigendian = False
    assert not np.array_equal(cloud_to_xyz(msg, drop_nan=False),
                              pts.astype(np.float64))


def test_nan_points_dropped_or_kept():
    nan, inf = float("nan"), float("inf")
    pts = [(1, 2, 3), (nan, 0, 0), (4, 5, 6), (0, 0, inf), (7, 8, 9)]
    intensity = [10.0, 20.0, 30.0, 40.0, 50.0]
    data = b"".join(struct.pack("<ffff", *p, i)
                    for p, i in zip(pts, intensity, strict=True))
    fields = [field("x", 0), field("y", 4), field("z", 8),
              field("intensity", 12)]
    msg = wire(make_cloud(fields, data, width=5, point_step=16))

    dropped = cloud_to_xyz(msg)
    np.testing.assert_array_equal(dropped, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    np.testing.assert_array_equal(
        cloud_to_arrays(msg, ["intensity"])["intensity"], [10, 30, 50])

    kept = cloud_to_xyz(msg, drop_nan=False)
    assert kept.shape == (5, 3)
    assert np.isnan(kept[1, 0]) and np.isposinf(kept[3, 2])
    np.testing.assert_array_equal(kept[[0, 2, 4]], dropped)
    np.testing.assert_array_equal(
        cloud_to_arrays(msg, ["intensity"], drop_nan=False)["intensity"],
        intensity)


def test_integer_xyz_and_count_gt_one_extra():
    # xyz as int16 (millimetres, say) and a 3-vector "normal" (count=3).
    pts = [(-1000, 0, 32767), (5, -6, 7)]
    normals = [(0.0, 0.0, 1.0), (0.6, 0.8, 0.0)]
    data = b"".join(struct.pack("<hhh2sfff", *p, b"\x00\x00", *n)
                    for p, n in zip(pts, normals, strict=True))
    fields = [field("x", 0, PointField.INT16), field("y", 2, PointField.INT16),
              field("z", 4, PointField.INT16), field("normal", 8, F32, 3)]
    msg = make_cloud(fields, data, width=2, point_step=20)
    xyz = cloud_to_xyz(msg)
    assert xyz.dtype == np.float64
    np.testing.assert_array_equal(xyz, np.array(pts, dtype=float))
    nrm = cloud_to_arrays(msg, ["normal"])["normal"]
    assert nrm.shape == (2, 3)
    np.testing.assert_array_equal(nrm, np.array(normals, np.float32))


def test_result_is_a_copy():
    data = b"".join(struct.pack("<fff", *p) for p in XYZ3)
    msg = make_cloud([field("x", 0), field("y", 4), field("z", 8)], data,
                     width=3, point_step=12)
    xyz = cloud_to_xyz(msg, drop_nan=False)
    xyz[:] = 0.0
    arr = cloud_to_arrays(msg, ["x"], drop_nan=False)["x"]
    arr[:] = 0.0
    np.testing.assert_array_equal(cloud_to_xyz(msg), np.array(XYZ3))


def test_empty_clouds():
    assert cloud_to_xyz(PointCloud2()).shape == (0, 3)
    assert cloud_to_xyz(PointCloud2(), drop_nan=False).shape == (0, 3)
    assert cloud_to_arrays(PointCloud2()) == {}
    fields = [field("x", 0), field("y", 4), field("z", 8), field("rgb", 16)]
    for h, w in ((1, 0), (0, 7), (3, 0)):
        msg = make_cloud(fields, b"", width=w, height=h, point_step=32,
                         row_step=w * 32)
        xyz = cloud_to_xyz(wire(msg))
        assert xyz.shape == (0, 3) and xyz.dtype == np.float64
        arrs = cloud_to_arrays(msg, ["rgb"])
        assert arrs["rgb"].shape == (0,) and arrs["rgb"].dtype == np.float32


# --------------------------------------------------------------------------
# malformed clouds
# --------------------------------------------------------------------------

def _good_fields():
    return [field("x", 0), field("y", 4), field("z", 8)]


def _good_data():
    return b"".join(struct.pack("<fff", *p) for p in XYZ3)


def test_missing_z_raises_and_names_it():
    msg = make_cloud([field("x", 0), field("y", 4)], _good_data(), width=3,
                     point_step=12)
    with pytest.raises(CloudFormatError, match=r"'z'"):
        cloud_to_xyz(msg)
    with pytest.raises(CloudFormatError, match=r"'z'"):
        cloud_to_arrays(msg)
    assert issubclass(CloudFormatError, ValueError)


def test_missing_extra_field_raises():
    msg = make_cloud(_good_fields(), _good_data(), width=3, point_step=12)
    with pytest.raises(CloudFormatError, match="rgb"):
        cloud_to_arrays(msg, ["rgb"])


@pytest.mark.parametrize("code", [0, 9, 42])
def test_unknown_datatype_raises(code):
    fields = [field("x", 0), field("y", 4), field("z", 8, code)]
    msg = make_cloud(fields, _good_data(), width=3, point_step=12)
    with pytest.raises(CloudFormatError, match=f"datatype code {code}"):
        cloud_to_xyz(msg)


def test_truncated_data_raises():
    msg = make_cloud(_good_fields(), _good_data()[:-1], width=3,
                     point_step=12)
    with pytest.raises(CloudFormatError, match="35 bytes.*36"):
        cloud_to_xyz(msg)
    # organised: data for 3 rows declared as 4
    data = _good_data() * 3
    msg = make_cloud(_good_fields(), data, width=3, height=4, point_step=12)
    with pytest.raises(CloudFormatError, match="height\\*row_step"):
        cloud_to_xyz(msg)


def test_xyz_count_not_one_raises():
    fields = [field("x", 0, F32, 2), field("y", 4), field("z", 8)]
    msg = make_cloud(fields, _good_data(), width=3, point_step=12)
    with pytest.raises(CloudFormatError, match="'x'.*count=1"):
        cloud_to_xyz(msg)


def test_field_beyond_point_step_raises():
    fields = [field("x", 0), field("y", 4), field("z", 8, F64)]
    msg = make_cloud(fields, _good_data(), width=3, point_step=12)
    with pytest.raises(CloudFormatError, match="point_step is 12"):
        cloud_to_xyz(msg)


def test_row_step_too_small_raises():
    msg = make_cloud(_good_fields(), _good_data(), width=3, point_step=12,
                     row_step=24)
    msg.height = 1
    msg.data = array.array("B", bytes(24))
    with pytest.raises(CloudFormatError, match="row_step"):
        cloud_to_xyz(msg)


def test_duplicate_field_raises():
    fields = _good_fields() + [field("x", 0)]
    msg = make_cloud(fields, _good_data(), width=3, point_step=12)
    with pytest.raises(CloudFormatError, match="duplicate"):
        cloud_to_xyz(msg)


# --------------------------------------------------------------------------
# writer
# --------------------------------------------------------------------------

def test_writer_layout_decoded_independently():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(7, 3))
    rgb = rng.integers(0, 2**24, size=7, dtype=np.uint32)
    inten = rng.uniform(0, 1, size=7)  # float64 -> stored as FLOAT32
    hdr = Header(frame_id="base_link")
    hdr.stamp.sec = 12
    msg = xyz_to_cloud(pts, hdr, {"rgb": rgb, "intensity": inten})

    assert msg.header.frame_id == "base_link" and msg.header.stamp.sec == 12
    assert (msg.height, msg.width) == (1, 7)
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields] == [
        ("x", 0, F32, 1), ("y", 4, F32, 1), ("z", 8, F32, 1),
        ("rgb", 12, PointField.UINT32, 1), ("intensity", 16, F32, 1)]
    assert msg.point_step == 20 and msg.row_step == 140
    assert not msg.is_bigendian and msg.is_dense
    assert len(msg.data) == 140

    # decode with struct, not with our reader
    raw = bytes(msg.data)
    for i in range(7):
        x, y, z, c, it = struct.unpack_from("<fffIf", raw, 20 * i)
        np.testing.assert_array_equal([x, y, z], pts[i].astype(np.float32))
        assert c == rgb[i]
        assert it == np.float32(inten[i])

    back = wire(msg)
    np.testing.assert_array_equal(cloud_to_xyz(back),
                                  pts.astype(np.float32).astype(np.float64))
    arrs = cloud_to_arrays(back, ["rgb", "intensity"])
    assert arrs["rgb"].dtype == np.uint32
    np.testing.assert_array_equal(arrs["rgb"], rgb)
    np.testing.assert_array_equal(arrs["intensity"], inten.astype(np.float32))


def test_writer_float64_roundtrip_exact_over_wire():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-5, 5, size=(1000, 3))
    msg = xyz_to_cloud(pts, Header(frame_id="world"), dtype=np.float64)
    assert [f.datatype for f in msg.fields] == [F64] * 3
    assert [f.offset for f in msg.fields] == [0, 8, 16]
    assert msg.point_step == 24
    np.testing.assert_array_equal(
        np.frombuffer(bytes(msg.data), "<f8").reshape(-1, 3), pts)
    back = wire(msg)
    assert back.header.frame_id == "world"
    np.testing.assert_array_equal(cloud_to_xyz(back), pts)


def test_writer_organised_with_nan_not_dense():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(20, 3))
    pts[7] = np.nan
    msg = xyz_to_cloud(pts, Header(), organised_shape=(4, 5))
    assert (msg.height, msg.width) == (4, 5)
    assert msg.row_step == 5 * 12 and len(msg.data) == 4 * 60
    assert msg.is_dense is False
    kept = cloud_to_xyz(msg, drop_nan=False)
    assert kept.shape == (20, 3) and np.isnan(kept[7]).all()
    np.testing.assert_array_equal(np.delete(kept, 7, axis=0),
                                  np.delete(pts, 7, axis=0).astype(np.float32))
    assert cloud_to_xyz(msg).shape == (19, 3)


def test_writer_empty_and_errors():
    msg = xyz_to_cloud(np.zeros((0, 3)), Header())
    assert (msg.height, msg.width, len(msg.data)) == (1, 0, 0)
    assert msg.is_dense
    assert cloud_to_xyz(wire(msg)).shape == (0, 3)

    pts = np.zeros((4, 3))
    with pytest.raises(ValueError):
        xyz_to_cloud(np.zeros((4, 2)), Header())
    with pytest.raises(ValueError):
        xyz_to_cloud(pts, Header(), organised_shape=(3, 2))
    with pytest.raises(ValueError):
        xyz_to_cloud(pts, Header(), dtype=np.int32)
    with pytest.raises(ValueError):
        xyz_to_cloud(pts, Header(), {"rgb": np.zeros(3)})
    with pytest.raises(ValueError):
        xyz_to_cloud(pts, Header(), {"z": np.zeros(4)})
