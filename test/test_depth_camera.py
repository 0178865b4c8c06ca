"""The depth-camera models (gpnet_ros.sim.depth_camera): each preset's error statistics against
the formula it claims (within 20%), on synthetic depth images whose truth is known."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gpnet_ros.core.cell_defaults import DEPTH_NOISE_STD
from gpnet_ros.sim.depth_camera import PRESETS, HandEyeError, camera_model, stereo_shadow
from gpnet_ros.sim.views import CameraIntrinsics

STEREO = ("d435", "d415", "d455")


def _plane(model, z: float) -> np.ndarray:
    return np.full((model.height, model.width), z, dtype=np.float32)


def test_ideal_is_the_cells_camera_with_its_gaussian_noise():
    m = PRESETS["ideal"]
    assert m.intrinsics() == CameraIntrinsics()
    depth = _plane(m, 0.6)
    out = m.apply(depth, np.random.default_rng(3))
    # the same draws as the project's clouds before camera models: depth + normal(0, std)
    same = depth + np.random.default_rng(3).normal(0, DEPTH_NOISE_STD, depth.shape).astype(np.float32)
    assert np.array_equal(out, same)
    assert np.std(out - depth) == pytest.approx(DEPTH_NOISE_STD, rel=0.2)


@pytest.mark.parametrize("name", STEREO)
@pytest.mark.parametrize("z", [0.5, 0.8])
def test_stereo_rms_follows_intels_formula(name, z):
    m = PRESETS[name]
    if z < m.min_range:
        pytest.skip("closer than the sensor's minimum range")
    out = m.apply(_plane(m, z), np.random.default_rng(0)) / (1 + m.scale_error)
    band = int(math.ceil(m.focal * m.baseline / z)) + 2
    err = out[:, band:] - z
    err = err[np.isfinite(err)]
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(m.depth_rms(z), rel=0.2)
    assert 1 + np.median(err) / z == pytest.approx(1.0, abs=2e-3)     # unbiased once the scale is removed


@pytest.mark.parametrize("name", STEREO)
def test_stereo_holes_left_band_and_scale(name):
    m, z = PRESETS[name], 0.8
    out = m.apply(_plane(m, z), np.random.default_rng(1))
    band = m.focal * m.baseline / z
    assert np.isnan(out[:, :int(band) - 1]).all()                    # the right imager does not see them
    inner = out[:, int(band) + 2:]
    assert np.mean(np.isnan(inner)) == pytest.approx(m.hole_fraction, rel=0.2)
    assert np.nanmedian(inner) == pytest.approx(z * (1 + m.scale_error), abs=2e-4)


@pytest.mark.parametrize("name", STEREO)
def test_stereo_shadow_left_of_a_near_object(name):
    m = PRESETS[name]
    z_far, z_near = 0.9, 0.6
    depth = _plane(m, z_far)
    left = m.width // 2
    depth[:, left:left + m.width // 5] = z_near
    expected = m.focal * m.baseline * (1 / z_near - 1 / z_far)
    exact = stereo_shadow(depth, m.focal, m.baseline)
    row = exact[m.height // 2, :left]
    band = int(math.ceil(m.focal * m.baseline / z_far))       # the image's own left band
    assert row[left - int(expected) + 1:].all() and not row[band + 1:left - int(expected) - 1].any()
    # through the whole model: the run of missing pixels left of the object's edge, median over rows
    out = m.apply(depth, np.random.default_rng(2))
    runs = []
    for r in range(m.height):
        k = left - 1
        while k >= 0 and np.isnan(out[r, k]):
            k -= 1
        runs.append(left - 1 - k)
    assert np.median(runs) == pytest.approx(expected, rel=0.2)


def test_dex_gamma_scale_and_correlated_noise():
    m = PRESETS["dex"]
    rng = np.random.default_rng(4)
    depth = _plane(m, 0.6)
    factors, noisy_rms = [], []
    for _ in range(300):
        out = m.apply(depth, rng).astype(float)
        factor = np.median(out) / 0.6
        factors.append(factor)
        residual = out - 0.6 * factor
        if np.std(residual) > 1e-4:
            noisy_rms.append(np.sqrt(np.mean(residual ** 2)))
    assert np.std(factors) == pytest.approx(math.sqrt(m.gamma_shape) * m.gamma_scale, rel=0.2)
    assert np.mean(factors) == pytest.approx(m.gamma_shape * m.gamma_scale, abs=0.01)
    assert len(noisy_rms) / 300 == pytest.approx(m.gp_rate, rel=0.2)
    # bilinear interpolation of i.i.d. samples: mean variance (2/3)^2 of theirs
    assert np.median(noisy_rms) == pytest.approx(2 / 3 * m.gp_sigma, rel=0.2)


def test_presets_resolutions_and_errors():
    d435 = camera_model("d435")
    assert (d435.width, d435.height) == (848, 480) and d435.focal == pytest.approx(446.8, abs=0.1)
    assert d435.min_range == pytest.approx(0.177, abs=1e-3)
    low = camera_model("d435@424x240")
    assert low.focal == pytest.approx(d435.focal / 2) and low.depth_rms(0.6) == pytest.approx(2 * d435.depth_rms(0.6))
    for bad in ("kinect", "d435@100x100", "d435@big", "kinect+calibrated", "d435+calibrated@424x240"):
        with pytest.raises(ValueError, match="camera model"):
            camera_model(bad)


def test_calibrated_camera_keeps_everything_but_the_depth_scale_bias():
    m = camera_model("d435@424x240+calibrated")
    low = camera_model("d435@424x240")
    assert m.name == "d435@424x240+calibrated" and m.scale_error == 0.0 and low.scale_error < 0
    assert replace(m, name=low.name, scale_error=low.scale_error) == low
    out = m.apply(_plane(m, 0.8), np.random.default_rng(1))
    assert np.nanmedian(out[:, int(m.focal * m.baseline / 0.8) + 2:]) == pytest.approx(0.8, abs=2e-4)


def test_hand_eye_error_is_the_size_asked_and_seeded():
    E = HandEyeError(0.01, 1.0, seed=5).matrix()
    assert np.linalg.norm(E[:3, 3]) == pytest.approx(0.01)
    assert np.degrees(np.linalg.norm(Rotation.from_matrix(E[:3, :3]).as_rotvec())) == pytest.approx(1.0)
    assert np.array_equal(E, HandEyeError(0.01, 1.0, seed=5).matrix())
    assert not np.array_equal(E, HandEyeError(0.01, 1.0, seed=6).matrix())
    assert HandEyeError.parse("0.003,0.5") == HandEyeError(0.003, 0.5)
    for bad in ("1cm", "0.01", "-0.01,1"):
        with pytest.raises(ValueError):
            HandEyeError.parse(bad)


@pytest.mark.slow
def test_gpnet_eval_renders_its_views_through_a_camera(tmp_path):
    """``gpnet eval --camera``: the views of --object files rendered by the preset; an unknown
    preset is a usage error naming the presets."""
    import json

    from cli_runs import gpnet, run

    out = tmp_path / "eval"
    r = run(gpnet("eval", "--planner", "antipodal", "--object", "soda_can:3", "--views", "1", "--no-sim",
                  "--camera", "d435@424x240", "--out", out))
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "results.json").read_text())["planners"]["antipodal"]["counts"]["objects"] == 1
    bad = run(gpnet("eval", "--planner", "antipodal", "--object", "soda_can:3", "--camera", "kinect", "--out", out))
    assert bad.returncode == 2 and "unknown camera model 'kinect'" in bad.stderr
