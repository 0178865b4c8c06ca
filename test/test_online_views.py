"""Training from a committed label set with views rendered online: each cloud a function of
(seed, step, index) whichever process renders it, a resumed run bit-identical to an
uninterrupted one, and online views geometrically the stored views' (same camera, same points)."""
from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from gpnet_ros.data.generate import GenerateConfig, generate_dataset
from gpnet_ros.data.storage import read_manifest, read_record
from gpnet_ros.model.checkpoint import read_checkpoint
from gpnet_ros.model.training_data import load_label_split
from gpnet_ros.objects.procedural import generate_objects
from gpnet_ros.sim.views import CameraIntrinsics, ViewRenderer
from gpnet_ros.training.online_views import OnlineViewConfig, SamplePrefetcher, _Renderers, online_sample
from gpnet_ros.training.train import train
from gpnet_ros.training.train_config import TrainConfig

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "labels_tiny"
CONFIG = TrainConfig(steps=4, batch_size=2, num_contacts=32, num_ap=60, num_reg=32, checkpoint_every=2, val_every=2,
                     val_objects=1, val_views=1, threads=1)


@pytest.fixture(scope="module")
def small():
    from test_training import SMALL

    return SMALL


@pytest.fixture(scope="module")
def objects_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("objects")


def _same_sample(a, b) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("points", "contact_idx", "pair_contact",
                                                                      "pair_anchor", "ap_sel", "reg_sel"))


@pytest.mark.slow
def test_an_online_cloud_depends_on_seed_step_and_index_only(small, objects_dir):
    objects, _ = load_label_split(FIXTURE, objects_dir / FIXTURE.name, "train")
    assert objects and all(o.render is not None and not o.views for o in objects)
    views = OnlineViewConfig()
    a = online_sample(objects, 0, 5, 1, CONFIG, small, views, _Renderers(4))
    b = online_sample(objects, 0, 5, 1, CONFIG, small, views, _Renderers(1))   # other worker state
    c = online_sample(objects, 0, 6, 1, CONFIG, small, views, _Renderers(4))
    assert _same_sample(a, b) and not _same_sample(a, c)
    with SamplePrefetcher(objects, 0, CONFIG, small, range(2), start=5, stop=7, workers=2) as pool:
        rendered = pool.batch(5)
    assert _same_sample(rendered[1], a)   # a spawned worker renders the same cloud


@pytest.mark.slow
def test_two_steps_from_the_committed_labels(small, objects_dir, tmp_path):
    out = tmp_path / "run"
    best = train(FIXTURE, out, small, replace(CONFIG, steps=2), progress=False, objects=objects_dir)
    assert 0.0 <= best["success@10"] <= 1.0
    rows = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "total" in r] == [0, 1]
    assert all(r["data_wait_s"] >= 0 for r in rows if "total" in r)
    ckpt = read_checkpoint(out / "last.pt")
    assert ckpt["dataset"]["manifest_id"] == json.loads((FIXTURE / "manifest.json").read_text())["manifest_id"]


@pytest.mark.slow
def test_killed_online_training_resumes_bit_identically(small, objects_dir, tmp_path):
    """`gpnet train --data <label set>` killed with SIGKILL past a checkpoint and resumed: the
    rows and the final weights of an uninterrupted run (the stored-view run's test, online)."""
    from cli_runs import gpnet, kill_when, run
    from test_training import KILL, _history, _write_config

    def timeless(rows):
        return [{k: v for k, v in r.items() if k not in ("elapsed_s", "data_wait_s")} for r in rows]

    ref = tmp_path / "ref"
    train(FIXTURE, ref, small, KILL, progress=False, objects=objects_dir)
    cfg = _write_config(tmp_path / "cfg.yaml", small, KILL)
    out, hist = tmp_path / "run", tmp_path / "run" / "history.jsonl"
    args = ("train", "--data", FIXTURE, "--objects", objects_dir, "--config", cfg, "--out", out)
    kill_when(gpnet(*args), lambda: any(r["step"] == 4 and "total" in r for r in _history(hist)))
    assert read_checkpoint(out / "last.pt")["step"] < KILL.steps
    resumed = run(gpnet(*args, "--resume"))
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert timeless(_history(hist)) == timeless(_history(ref / "history.jsonl"))
    a, b = read_checkpoint(ref / "last.pt"), read_checkpoint(out / "last.pt")
    assert a["step"] == b["step"] == KILL.steps
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])


def test_validation_views_are_fixed_by_seed_and_cached(small, objects_dir):
    from gpnet_ros.eval.harness import label_objects

    folder = objects_dir / FIXTURE.name
    first = label_objects(FIXTURE, folder, "val", views=2)
    cached = sorted((folder / "tiny" / "views").glob("*_2.npz"))
    assert len(cached) == len(first) == 2
    shutil.rmtree(folder / "tiny" / "views")
    again = label_objects(FIXTURE, folder, "val", views=2)   # rendered anew: the same clouds
    assert all(np.array_equal(u, v) for a, b in zip(first, again, strict=True)
               for u, v in zip(a.views, b.views, strict=True))


@pytest.mark.slow
def test_online_views_match_the_stored_views(tmp_path):
    """The online renderer at a stored view's camera gives that view's points: the geometry
    training sees is the stored datasets'."""
    objects = tmp_path / "objects"
    generate_objects(objects, 1, seed=0, categories=("mug", "bottle"))
    data = tmp_path / "data"
    generate_dataset(objects, data, GenerateConfig(grasps_per_object=20, views=2, seed=3), workers=1, progress=False)
    for entry in read_manifest(data)["objects"]:
        rec = read_record(data / entry["file"])
        info, a = rec.object_info, rec.arrays
        with ViewRenderer(info["mesh_path"], a["T_world_model"]) as renderer:
            for v in range(rec.num_views):
                online = renderer.render(a["view_T_object_camera"][v], CameraIntrinsics(), a["T_world_object"])
                assert online.points.shape == rec.view(v).shape
                assert np.allclose(online.points, rec.view(v), atol=1e-6)


@pytest.mark.slow
def test_own_objects_are_labelled_and_trained_on_beside_the_committed_set(small, objects_dir, tmp_path):
    """The user's path: a folder of their meshes -> `gpnet data labels --files` -> a label set,
    then `gpnet train` on it and the committed set together, then `gpnet eval` on it."""
    from cli_runs import gpnet, run

    meshes = tmp_path / "my_parts"
    generate_objects(tmp_path / "made", 2, seed=5, categories=("bottle", "tissue_box"))
    meshes.mkdir()
    for obj in sorted((tmp_path / "made").glob("*.obj")):
        shutil.copy(obj, meshes / obj.name)
    mine = tmp_path / "labels" / "mine"
    res = run(gpnet("data", "labels", "--files", meshes, "--work", tmp_path / "work", "--out", mine, "--workers", "1"))
    assert res.returncode == 0, res.stderr[-3000:]
    manifest = json.loads((mine / "manifest.json").read_text())
    assert manifest["counts"]["objects"] == 4 and manifest["shards"][0]["recipe"]["files"]
    out = tmp_path / "run"
    best = train([FIXTURE, mine], out, small, replace(CONFIG, steps=2), progress=False, objects=objects_dir)
    assert 0.0 <= best["success@10"] <= 1.0
    assert len(read_checkpoint(out / "last.pt")["dataset"]["shards"]) == 2
    res = run(gpnet("eval", "--planner", "random", "--data", mine, "--objects", objects_dir, "--split", "test",
                    "--views", "1", "--no-sim", "--out", tmp_path / "eval"))
    assert res.returncode == 0 and (tmp_path / "eval" / "results.json").is_file(), res.stderr[-3000:]


@pytest.mark.slow
def test_the_stored_views_baseline_trains_on_fixed_views(small, objects_dir, tmp_path):
    """stored_views=N: N views per object rendered once (cached) and sampled as stored views."""
    out = tmp_path / "run"
    train(FIXTURE, out, small, replace(CONFIG, steps=2, stored_views=2), progress=False, objects=objects_dir)
    cached = sorted((objects_dir / FIXTURE.name / "views_train").glob("*_2.npz"))
    assert len(cached) == 2   # the two training objects
    rows = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "total" in r] == [0, 1] and not any("data_wait_s" in r for r in rows)


def test_online_views_draw_camera_presets(small, objects_dir, tmp_path):
    """``view_cameras``: each view is rendered by one preset drawn from the view's generator (its
    resolution and noise), repeatably; an unknown preset is refused in the config."""
    from gpnet_ros.training.online_views import render_cloud
    from gpnet_ros.training.train_config import load_config

    objects, _ = load_label_split(FIXTURE, objects_dir / FIXTURE.name, "train")
    obj = objects[0]
    ideal = render_cloud(obj, np.random.default_rng(3), OnlineViewConfig(), _Renderers(1))
    views = OnlineViewConfig(cameras=("d435@424x240",))
    stereo = render_cloud(obj, np.random.default_rng(3), views, _Renderers(1))
    again = render_cloud(obj, np.random.default_rng(3), views, _Renderers(1))
    assert np.array_equal(stereo, again)
    assert len(stereo) != len(ideal)          # another resolution and field of view
    with pytest.raises(ValueError, match="unknown camera model"):
        TrainConfig(view_cameras=("kinect",))
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("train:\n  view_cameras: [ideal, dex]\n")
    assert load_config(cfg)[1].view_cameras == ("ideal", "dex")


def test_online_views_carry_a_drawn_hand_eye_error(small, objects_dir, tmp_path):
    """``view_extrinsic_error``: each cloud is moved rigidly (distances between its points kept)
    by a hand-eye error of at most the sizes given, repeatably; its centroid moves by more than
    nothing and by no more than the error's translation plus its rotation's lever arm (the
    camera is at most 0.6 m away)."""
    from gpnet_ros.training.online_views import believed_cloud, render_cloud
    from gpnet_ros.training.train_config import load_config

    objects, _ = load_label_split(FIXTURE, objects_dir / FIXTURE.name, "train")
    plain = render_cloud(objects[0], np.random.default_rng(5), OnlineViewConfig(), _Renderers(1))
    moved = render_cloud(objects[0], np.random.default_rng(5), OnlineViewConfig(extrinsic_error=(0.01, 1.0)),
                         _Renderers(1))
    again = render_cloud(objects[0], np.random.default_rng(5), OnlineViewConfig(extrinsic_error=(0.01, 1.0)),
                         _Renderers(1))
    assert np.array_equal(moved, again) and moved.shape == plain.shape
    assert np.allclose(np.linalg.norm(moved - moved[0], axis=1), np.linalg.norm(plain - plain[0], axis=1), atol=1e-9)
    shift = np.linalg.norm(moved.mean(axis=0) - plain.mean(axis=0))
    assert 0 < shift <= 0.01 + np.deg2rad(1.0) * 0.6
    # the formula: the real camera's points placed by the believed pose
    T_oc = np.eye(4)
    T_oc[:3, 3] = [0.0, 0.0, 0.5]
    assert np.allclose(believed_cloud(T_oc[None, :3, 3], T_oc, (0.0, 0.0), np.random.default_rng(0)), T_oc[:3, 3])
    with pytest.raises(ValueError, match="view_extrinsic_error"):
        TrainConfig(view_extrinsic_error=(0.01,))
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("train:\n  view_extrinsic_error: [0.003, 0.5]\n  train_fraction: 0.25\n")
    assert load_config(cfg)[1].view_extrinsic_error == (0.003, 0.5)


def test_a_training_share_is_nested_and_fixed_by_the_names(small, objects_dir):
    """``train_fraction``: a quarter is inside a half is inside the whole, whatever order the
    objects come in; out-of-range shares are refused."""
    from gpnet_ros.training.train_data import training_share

    class Named:
        def __init__(self, name):
            self.name = name

    objs = [Named(f"obj_{i:03d}") for i in range(40)]
    quarter, half = training_share(objs, 0.25), training_share(objs, 0.5)
    assert len(quarter) == 10 and len(half) == 20 and len(training_share(objs, 1.0)) == 40
    assert {o.name for o in quarter} < {o.name for o in half}
    assert [o.name for o in training_share(objs[::-1], 0.25)] == [o.name for o in quarter][::-1]
    assert len(training_share(objs, 0.01)) == 1
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="train_fraction"):
            TrainConfig(train_fraction=bad)
