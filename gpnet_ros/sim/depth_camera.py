"""Depth-camera models (ROS-free): what a real depth sensor does to a rendered depth image, and
the hand-eye error between the camera pose a robot believes and the real one.

A :class:`CameraModel` maps a noise-free depth image (metres along the optical axis, ``NaN`` =
no return; gpnet_ros.sim.views.render_depth) to the image the sensor would report. Presets
(:data:`PRESETS`, every number sourced in docs/CAMERAS.md):

- ``ideal``: the cell's camera as shipped (320x240, 45 degree vertical field of view, i.i.d.
  Gaussian depth noise of ``DEPTH_NOISE_STD``); bit-identical to the project's earlier clouds;
- ``d435``, ``d415``, ``d455``: Intel RealSense active stereo at its recommended depth
  resolution, field of view and baseline. In order: the stereo shadow (pixels the right imager
  cannot see: left of every near object, a band of f*b*(1/z_near - 1/z_far) pixels, and the
  image's left band of f*b/z pixels), the minimum range f*b/126 (126 disparities searched),
  edge dropouts and flying pixels at depth discontinuities, disparity noise of ``subpixel``
  pixels (depth RMS z^2 * subpixel / (f * b), Intel's formula), random holes (the datasheet's
  fill rate) and a fixed depth-scale bias;
- ``dex``: the training noise of Dex-Net 2.0 / VGN / GIGA: a per-image multiplicative
  gamma(shape, scale) depth factor and, with probability ``gp_rate``, Gaussian noise of
  ``gp_sigma`` drawn at 1/``gp_downscale`` resolution and upsampled bilinearly.

Frames: the image is the left imager's (the depth origin of a D4xx); the right imager sits
``baseline`` along the optical frame's +x. :class:`HandEyeError` is ``T_believed_real``: the
real camera's optical frame in the one the robot believes (real = believed @ error).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from gpnet_ros.core.cell_defaults import DEPTH_NOISE_STD
from gpnet_ros.sim.views import CameraIntrinsics

#: Disparities a D4xx searches (its minimum range is f * baseline / 126; docs/CAMERAS.md).
DISPARITY_SEARCH_RANGE = 126


@dataclass(frozen=True)
class CameraModel:
    """One depth sensor. ``kind``: ``gaussian`` (i.i.d. noise of ``noise_std``), ``stereo``
    (active stereo, the fields from ``baseline`` to ``scale_error``) or ``dex``.

    Geometry: ``width`` x ``height`` pixels, square pixels with ``hfov_deg`` horizontal field of
    view (``None``: ``vfov_deg`` vertical), clipping ``near`` / ``far`` m. Stereo: ``baseline``
    m, ``subpixel`` px (disparity RMS), ``hole_fraction`` of pixels in holes of ``hole_size``
    px, ``edge_jump`` m (a depth step that makes an edge), ``edge_dropout`` / ``flying_fraction``
    of edge pixels lost / mixed between their two sides, ``scale_error`` (reported = true *
    (1 + scale_error)). Dex: ``gamma_shape``, ``gamma_scale``, ``gp_sigma`` m, ``gp_downscale``,
    ``gp_rate``."""

    name: str
    kind: str = "gaussian"
    width: int = 320
    height: int = 240
    hfov_deg: float | None = None
    vfov_deg: float = 45.0
    near: float = 0.05
    far: float = 2.0
    noise_std: float = 0.0
    baseline: float = 0.0
    subpixel: float = 0.0
    hole_fraction: float = 0.0
    hole_size: int = 4
    edge_jump: float = 0.01
    edge_dropout: float = 0.0
    flying_fraction: float = 0.0
    scale_error: float = 0.0
    gamma_shape: float = 1000.0
    gamma_scale: float = 0.001
    gp_sigma: float = 0.0
    gp_downscale: int = 4
    gp_rate: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("gaussian", "stereo", "dex"):
            raise ValueError(f"camera model {self.name!r}: kind must be gaussian, stereo or dex, not {self.kind!r}")
        if self.width < 8 or self.height < 8:
            raise ValueError(f"camera model {self.name!r}: image of {self.width}x{self.height} px is too small")
        if self.kind == "stereo" and not (self.baseline > 0 and self.subpixel >= 0):
            raise ValueError(f"camera model {self.name!r}: a stereo camera needs baseline > 0 and subpixel >= 0")

    @property
    def focal(self) -> float:
        """Focal length in pixels (square pixels)."""
        if self.hfov_deg is not None:
            return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)
        return (self.height / 2.0) / math.tan(math.radians(self.vfov_deg) / 2.0)

    @property
    def min_range(self) -> float:
        """Nearest depth the sensor reports, m (stereo: f * b / 126; otherwise ``near``)."""
        return self.focal * self.baseline / DISPARITY_SEARCH_RANGE if self.kind == "stereo" else self.near

    def intrinsics(self) -> CameraIntrinsics:
        """Pinhole intrinsics to render with (principal point at the image centre)."""
        if self.hfov_deg is None:
            return CameraIntrinsics.from_fov(self.width, self.height, self.vfov_deg, self.near, self.far)
        f = self.focal
        return CameraIntrinsics(self.width, self.height, f, f, (self.width - 1) / 2.0, (self.height - 1) / 2.0,
                                self.near, self.far)

    def depth_rms(self, z: np.ndarray | float) -> np.ndarray | float:
        """Expected depth RMS error at depth ``z`` m (stereo: z^2 * subpixel / (f * b))."""
        if self.kind == "stereo":
            return np.asarray(z) ** 2 * self.subpixel / (self.focal * self.baseline)
        return np.full_like(np.asarray(z, dtype=float), self.noise_std)

    def apply(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The sensor's ``(H, W)`` float32 depth for the noise-free ``depth`` (same shape, metres,
        ``NaN`` = no return) rendered with :meth:`intrinsics`; draws from ``rng``."""
        depth = np.asarray(depth, dtype=np.float32)
        if self.kind == "gaussian":
            if self.noise_std <= 0:
                return depth.copy()
            return depth + rng.normal(0, self.noise_std, depth.shape).astype(np.float32)
        if self.kind == "dex":
            return _dex_noise(self, depth, rng)
        return _stereo(self, depth, rng)

    def scaled(self, factor: float) -> "CameraModel":
        """The same sensor in a mode of ``factor`` times the resolution (a D4xx offers 424x240,
        640x360 beside 848x480): the disparity noise in pixels stays, so the depth RMS grows."""
        w, h = int(round(self.width * factor)), int(round(self.height * factor))
        return replace(self, name=f"{self.name}@{w}x{h}", width=w, height=h)


def stereo_shadow(depth: np.ndarray, focal: float, baseline: float, tolerance: float = 0.5) -> np.ndarray:
    """``(H, W)`` bool: pixels of the left image that the right imager (``baseline`` m along +x)
    does not see: occluded by a nearer surface to their right, or beyond the right image's left
    edge. A pixel at column u maps to u - f*b/z in the right image; it is hidden when some pixel
    to its right maps at least ``tolerance`` px further left."""
    valid = np.isfinite(depth) & (depth > 0)
    disparity = np.where(valid, focal * baseline / np.where(valid, depth, 1.0), 0.0)
    u = np.arange(depth.shape[1], dtype=float)[None, :]
    right_u = np.where(valid, u - disparity, np.inf)
    # the smallest right-image column of any pixel strictly to the right
    suffix_min = np.minimum.accumulate(right_u[:, ::-1], axis=1)[:, ::-1]
    right_of = np.concatenate([suffix_min[:, 1:], np.full((depth.shape[0], 1), np.inf)], axis=1)
    return valid & ((right_of < right_u - tolerance) | (right_u < 0))


def depth_edges(depth: np.ndarray, jump: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixels beside a depth step of more than ``jump`` m (or beside a pixel with no return), and
    for each the depth across the step (the largest step among its 4 neighbours): (mask (H, W)
    bool, other (H, W) float32)."""
    z = np.where(np.isfinite(depth), depth, np.nan).astype(np.float32)
    padded = np.pad(z, 1, mode="edge")   # the image border is no edge
    h, w = z.shape
    step = np.zeros_like(z)
    other = z.copy()
    edge = np.zeros(z.shape, dtype=bool)
    for dv, du in ((0, 1), (2, 1), (1, 0), (1, 2)):
        n = padded[dv:dv + h, du:du + w]
        hole = np.isnan(n) & np.isfinite(z)
        d = np.abs(np.where(np.isnan(n), 0.0, n - z))
        bigger = np.isfinite(n) & (d > jump) & (d > step)
        step = np.where(bigger, d, step)
        other = np.where(bigger, n, other)
        edge |= bigger | hole
    return edge & np.isfinite(z), other


def _stereo(m: CameraModel, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    z = depth.astype(np.float64).copy()
    f = m.focal
    z[stereo_shadow(depth, f, m.baseline)] = np.nan
    z[z < m.min_range] = np.nan
    edge, other = depth_edges(z.astype(np.float32), m.edge_jump)
    draw = rng.random(z.shape)
    lost = edge & (draw < m.edge_dropout)
    flying = edge & ~lost & (draw < m.edge_dropout + m.flying_fraction) & np.isfinite(other)
    mix = rng.random(z.shape)
    z = np.where(flying, mix * z + (1.0 - mix) * other, z)
    z[lost] = np.nan
    fb = f * m.baseline
    disparity = fb / z + rng.normal(0.0, m.subpixel, z.shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.where(disparity > 0, fb / disparity, np.nan)
    z[_holes(z.shape, m.hole_fraction, m.hole_size, rng)] = np.nan
    return (z * (1.0 + m.scale_error)).astype(np.float32)


def _holes(shape: tuple[int, int], fraction: float, size: int, rng: np.random.Generator) -> np.ndarray:
    """Holes of ``size`` x ``size`` px covering about ``fraction`` of an image of ``shape``."""
    if fraction <= 0:
        return np.zeros(shape, dtype=bool)
    coarse = rng.random((-(-shape[0] // size), -(-shape[1] // size))) < fraction
    return np.kron(coarse, np.ones((size, size), dtype=bool))[:shape[0], :shape[1]]


def upsample_bilinear(coarse: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``coarse`` (h, w) resampled bilinearly to ``shape`` (H, W), corners aligned."""
    h, w = coarse.shape
    rows = np.linspace(0, h - 1, shape[0])
    cols = np.linspace(0, w - 1, shape[1])
    r0 = np.minimum(np.floor(rows).astype(int), max(h - 2, 0))
    c0 = np.minimum(np.floor(cols).astype(int), max(w - 2, 0))
    r1, c1 = np.minimum(r0 + 1, h - 1), np.minimum(c0 + 1, w - 1)
    fr, fc = (rows - r0)[:, None], (cols - c0)[None, :]
    top = coarse[r0][:, c0] * (1 - fc) + coarse[r0][:, c1] * fc
    bottom = coarse[r1][:, c0] * (1 - fc) + coarse[r1][:, c1] * fc
    return top * (1 - fr) + bottom * fr


def _dex_noise(m: CameraModel, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    z = depth.astype(np.float64) * rng.gamma(m.gamma_shape, m.gamma_scale)
    if rng.random() < m.gp_rate:
        h, w = depth.shape
        coarse = rng.normal(0.0, m.gp_sigma, (max(h // m.gp_downscale, 2), max(w // m.gp_downscale, 2)))
        z = z + upsample_bilinear(coarse, (h, w))
    return z.astype(np.float32)


_D4XX = dict(kind="stereo", subpixel=0.08, hole_fraction=0.01, hole_size=4, edge_jump=0.01, edge_dropout=0.5,
             flying_fraction=0.25, scale_error=-0.019, near=0.05, far=4.0)

#: The presets by name (docs/CAMERAS.md sources every number).
PRESETS: dict[str, CameraModel] = {
    "ideal": CameraModel("ideal", noise_std=DEPTH_NOISE_STD),
    "d435": CameraModel("d435", width=848, height=480, hfov_deg=87.0, vfov_deg=58.0, baseline=0.050, **_D4XX),
    "d415": CameraModel("d415", width=1280, height=720, hfov_deg=65.0, vfov_deg=40.0, baseline=0.055, **_D4XX),
    "d455": CameraModel("d455", width=848, height=480, hfov_deg=87.0, vfov_deg=58.0, baseline=0.095, **_D4XX),
    "dex": CameraModel("dex", kind="dex", gamma_shape=1000.0, gamma_scale=0.001, gp_sigma=0.005, gp_downscale=4,
                       gp_rate=0.5),
}


#: Suffix of a camera whose fixed depth-scale bias is calibrated out (``d435+calibrated``)
CALIBRATED = "+calibrated"


def camera_model(name: str) -> CameraModel:
    """The preset ``name``; ``NAME@WxH`` picks another resolution of it (e.g. ``d435@424x240``);
    a trailing ``+calibrated`` removes its fixed depth-scale bias (``scale_error``), as the
    hand-eye calibration's depth scale does in the cell (``d435+calibrated``: the clouds a
    calibrated D435 gives; random per-image scales, ``dex``'s, stay)."""
    if name.endswith(CALIBRATED):
        model = camera_model(name[: -len(CALIBRATED)])
        return replace(model, name=model.name + CALIBRATED, scale_error=0.0)
    base, _, mode = name.partition("@")
    if base not in PRESETS:
        raise ValueError(f"unknown camera model {name!r}; choose one of {', '.join(PRESETS)} "
                         f"(optionally @WxH, then {CALIBRATED})")
    model = PRESETS[base]
    if not mode:
        return model
    try:
        w, h = (int(v) for v in mode.lower().split("x"))
    except ValueError:
        raise ValueError(f"camera model {name!r}: the resolution must read WxH, e.g. {base}@424x240") from None
    if w * model.height != h * model.width:
        raise ValueError(f"camera model {name!r}: {w}x{h} does not keep {model.width}x{model.height}'s aspect")
    return model.scaled(w / model.width)


@dataclass(frozen=True)
class HandEyeError:
    """A hand-eye calibration error: the real camera is ``translation`` m away from where the robot
    believes it, along a random axis, and turned ``rotation_deg`` about another (axes seeded)."""

    translation: float = 0.0
    rotation_deg: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.translation) and math.isfinite(self.rotation_deg)) or self.translation < 0 \
                or self.rotation_deg < 0:
            raise ValueError(f"hand-eye error must be finite and >= 0, got {self.translation} m, "
                             f"{self.rotation_deg} deg")

    @property
    def is_zero(self) -> bool:
        return self.translation == 0 and self.rotation_deg == 0

    def matrix(self) -> np.ndarray:
        """(4,4) T_believed_real."""
        rng = np.random.default_rng(self.seed)
        t_axis, r_axis = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(r_axis * math.radians(self.rotation_deg)).as_matrix()
        T[:3, 3] = self.translation * t_axis
        return T

    @staticmethod
    def parse(text: str, seed: int = 0) -> "HandEyeError":
        """``"M,DEG"`` (e.g. ``"0.01,1"``: 10 mm and 1 degree)."""
        try:
            t, r = (float(v) for v in text.split(","))
        except ValueError:
            raise ValueError(f"extrinsic error {text!r} must read M,DEG (metres, degrees), e.g. 0.01,1") from None
        return HandEyeError(t, r, seed)

