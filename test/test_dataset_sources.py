"""Dataset v2 sources: the procedural shape families, pybullet_data's random_urdfs (000-299
train, 300-399 val) and the guard that keeps random_urdfs 400-999 out of every dataset; the
train / val / test split; grasp depths chosen before the trials; training on several shards
with model selection on the val split only."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh
from cli_runs import REPO

from gpnet_ros.core.grasp_frame import GraspPoses, contacts_to_pose
from gpnet_ros.core.reserved_objects import ReservedObjectError, check_dataset_source, random_urdf_index
from gpnet_ros.data.generate import GenerateConfig, generate_dataset
from gpnet_ros.data.storage import read_manifest, split_objects, write_manifest
from gpnet_ros.objects.families import FAMILIES, LONGEST_SIDE, MAX_SHORTEST_SIDE
from gpnet_ros.objects.meshio import is_solid
from gpnet_ros.objects.model import read_object
from gpnet_ros.objects.procedural import generate_object, generate_objects
from gpnet_ros.objects.random_urdfs import import_random_urdfs, parse_range
from gpnet_ros.sim.trial import choose_depths
from gpnet_ros.sim.world import TrialWorld


@pytest.mark.parametrize("family", FAMILIES)
def test_family_objects_are_solid_sized_and_reproducible(family, tmp_path):
    for seed in range(3):
        model = generate_object(family, seed, tmp_path / "a")
        mesh = trimesh.load(model.mesh_path, force="mesh", process=False)
        assert is_solid(mesh) and model.collision_paths, (family, seed)
        e = np.sort(model.extents)
        assert LONGEST_SIDE[0] * 0.5 < e[2] <= LONGEST_SIDE[1] + 1e-6
        assert e[1 if family == "plate" else 0] <= MAX_SHORTEST_SIDE + 1e-6  # the stroke closes on it
        parts = [trimesh.load(p, force="mesh") for p in model.collision_paths]
        lo = np.min([p.bounds[0] for p in parts], axis=0)
        hi = np.max([p.bounds[1] for p in parts], axis=0)
        np.testing.assert_allclose(lo, mesh.bounds[0], atol=2e-3)  # the parts cover the mesh
        np.testing.assert_allclose(hi, mesh.bounds[1], atol=2e-3)
        again = generate_object(family, seed, tmp_path / "b")
        assert Path(again.mesh_path).read_bytes() == Path(model.mesh_path).read_bytes()
    other = generate_object(family, 3, tmp_path / "a")
    assert Path(other.mesh_path).read_bytes() != Path(model.mesh_path).read_bytes()


def test_reserved_random_urdfs_are_refused_everywhere_they_could_enter():
    # reserved names are built, never written out: no file of the project may name one
    for text in (f"random_urdfs_{400}", f"/x/pybullet_data/random_urdfs/{999}/999.urdf", f"random_urdfs/{512}"):
        with pytest.raises(ReservedObjectError, match="reserved"):
            check_dataset_source(text)
    with pytest.raises(ReservedObjectError):
        check_dataset_source(f"random_urdfs_{1000}")  # every digit counts, not the first three
    for text in ("random_urdfs_399", "/x/pybullet_data/random_urdfs/000/000.urdf", "mug_0400", "my/objects/mug.urdf"):
        check_dataset_source(text)  # allowed
    for text in ("/x/site-packages/pybullet_data/objects/mug.urdf", "/x/pybullet_data/duck_vhacd.urdf"):
        with pytest.raises(ReservedObjectError, match="evaluation-only"):
            check_dataset_source(text)
    assert parse_range("0-399") == range(0, 400) and parse_range("7") == range(7, 8)
    for bad in ("0-400", "450", "x-3", "5-2"):
        with pytest.raises(ValueError):
            parse_range(bad)
    with pytest.raises(ReservedObjectError):
        import_random_urdfs(range(398, 402), Path("/nonexistent"))  # refused before loading anything


def test_no_file_of_the_repository_names_a_reserved_object():
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    pattern = re.compile(r"random_urdfs[/\\_](\d+)")
    named = []
    for f in files:
        path = REPO / f
        if path.suffix in (".pt", ".png", ".npz", ".mcap") or not path.is_file():
            continue
        text = path.read_text(errors="replace")
        named += [(f, m.group(0)) for m in pattern.finditer(text) if int(m.group(1)) >= 400]
    assert named == []


def test_random_urdfs_import_at_their_urdf_scale_and_split_by_index(tmp_path):
    models = import_random_urdfs(range(0, 2), tmp_path)
    assert [m.name for m in models] == ["random_urdfs_000", "random_urdfs_001"]
    for m in models:
        assert m.category == "random_urdfs" and random_urdf_index(m.source) == random_urdf_index(m.name)
        assert read_object(tmp_path / f"{m.name}.json").category == "random_urdfs"
        assert 0.02 < max(m.extents) < 0.2  # the URDF's 0.015 mesh scale, not the raw mesh units
    names = {"random_urdfs": ["random_urdfs_000", "random_urdfs_299", "random_urdfs_300", "random_urdfs_399"],
             "mug": [f"mug_{i:04d}" for i in range(10)]}
    split = split_objects(names, 0.2, seed=0, val_fraction=0.1)
    assert [split[n] for n in names["random_urdfs"]] == ["train", "train", "val", "val"]
    mugs = [split[n] for n in names["mug"]]
    assert mugs.count("test") == 2 and mugs.count("val") == 1 and mugs.count("train") == 7
    with pytest.raises(ReservedObjectError):
        split_objects({"random_urdfs": [f"random_urdfs_{400}"]}, 0.2, seed=0)


def test_depth_backs_a_top_down_grasp_off_the_table_on_a_low_object(tmp_path):
    """A 14 mm high plate: the top-down pinch of its edge collides at depth 0 (the pads reach
    into the table) and is kept at the first depth that clears it."""
    model = generate_object("plate", 1, tmp_path)
    with TrialWorld() as world:
        stable = world.settle(model, 0)
        mesh = trimesh.load(model.mesh_path, force="mesh", process=False)
        mesh.apply_transform(stable.T_object_model)
        lo, hi = mesh.bounds
        assert hi[2] < 0.016  # lies flat
        z = 0.5 * hi[2]
        y = 0.5 * (lo[1] + hi[1])
        c1, c2 = np.array([[lo[0], y, z]]), np.array([[hi[0], y, z]])
        if hi[0] - lo[0] > 0.08:  # pinch across the narrower side instead
            x = 0.5 * (lo[0] + hi[0])
            c1, c2 = np.array([[x, lo[1], z]]), np.array([[x, hi[1], z]])
        grasp = contacts_to_pose(c1, c2, np.zeros(1))  # phi = 0: top-down
        assert grasp.rotations[0, 2, 2] < -0.99
        shifts = np.arange(0.0, 0.0161, 0.004)
        depth = choose_depths(world, stable, grasp, shifts)
        assert 0.0 < depth[0] <= 0.016
        assert np.isnan(choose_depths(world, stable, grasp, shifts[:1])[0])  # depth 0 alone collides
        below = GraspPoses(grasp.centres - [0, 0, 0.05], grasp.rotations, grasp.widths)
        assert np.isnan(choose_depths(world, stable, below, shifts)[0])


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    """Two tiny shards: three cuboids, and random_urdfs 000 and 300 (train, val)."""
    config = GenerateConfig(grasps_per_object=40, views=2, seed=3)
    a_obj = tmp_path_factory.mktemp("a_objects")
    generate_objects(a_obj, 3, seed=0, categories=("cuboid",))
    b_obj = tmp_path_factory.mktemp("b_objects")
    import_random_urdfs(range(0, 1), b_obj)
    import_random_urdfs(range(300, 301), b_obj)
    a, b = tmp_path_factory.mktemp("a"), tmp_path_factory.mktemp("b")
    generate_dataset(a_obj, a, config, workers=1, progress=False)
    generate_dataset(b_obj, b, config, workers=1, progress=False)
    return a, b


def test_ground_truth_is_the_tcp_the_trial_reached(shards):
    from gpnet_ros.core.trial_label import TrialLabel
    from gpnet_ros.data.storage import read_record
    from gpnet_ros.eval.harness import dataset_objects

    obj = dataset_objects(shards[0], "train", views=1)[0]
    entry = next(e for e in read_manifest(shards[0])["objects"] if e["name"] == obj.name)
    a = read_record(shards[0] / entry["file"]).arrays
    pos = a["grasp_labels"] == TrialLabel.SUCCESS
    assert np.any(a["grasp_depths"][pos] > 0)
    shift = np.linalg.norm(obj.gt_centres - a["grasp_centres"][pos], axis=1)
    np.testing.assert_allclose(shift, a["grasp_depths"][pos], atol=1e-5)
    assert np.all(obj.gt_centres[:, 2] >= a["grasp_centres"][pos][:, 2] - 0.016 - 1e-6)


def test_training_data_refuses_a_record_from_an_evaluation_only_model(shards, tmp_path):
    import json as _json

    from gpnet_ros.data.storage import read_record, write_record
    from gpnet_ros.model.training_data import load_split

    copy = tmp_path / "copy"
    shutil.copytree(shards[0], copy)
    manifest = read_manifest(copy)
    entry = next(e for e in manifest["objects"] if e["split"] == "train")
    arrays = dict(read_record(copy / entry["file"]).arrays)
    info = _json.loads(str(arrays["object_json"]))
    info["source"] = "/x/site-packages/pybullet_data/objects/mug.urdf"
    arrays["object_json"] = np.array(_json.dumps(info))
    entry["sha256"] = write_record(copy / entry["file"], arrays)
    write_manifest(copy, {k: v for k, v in manifest.items() if k != "manifest_id"})
    with pytest.raises(ReservedObjectError, match="evaluation-only"):
        load_split(copy, "train")


def test_shard_manifests_hold_splits_by_source(shards):
    a, b = (read_manifest(s) for s in shards)
    assert a["counts"]["train"] == a["counts"]["val"] == a["counts"]["test"] == 1
    assert a["splits_by_category"] == {"cuboid": {"train": 1, "val": 1, "test": 1}}
    assert {e["name"]: e["split"] for e in b["objects"]} == {"random_urdfs_000": "train", "random_urdfs_300": "val"}
    assert a["generator"]["version"] == 2 and a["label_shares"]["collision"] < 0.02


@pytest.mark.slow
def test_training_pools_shards_and_selects_on_their_val_splits(shards, tmp_path):
    from test_training import CONFIG, SMALL

    from gpnet_ros.model.checkpoint import read_checkpoint
    from gpnet_ros.training.train import train
    from gpnet_ros.training.train_config import TrainingError
    from gpnet_ros.training.train_data import validation_objects

    val = validation_objects(list(shards), 4, views=1)
    assert {o.category for o in val} == {"cuboid", "random_urdfs"}  # one from each shard
    assert "random_urdfs_300" in {o.name for o in val}
    train(list(shards), tmp_path / "run", SMALL, replace(CONFIG, val_objects=2), progress=False)
    info = read_checkpoint(tmp_path / "run" / "last.pt")["dataset"]
    assert info["train_objects"] == 2 and len(info["shards"]) == 2 and "+" in info["manifest_id"]
    val_names = set(info["val_objects"])
    test_names = {e["name"] for s in shards for e in read_manifest(s)["objects"] if e["split"] == "test"}
    assert val_names and not val_names & test_names  # model selection never sees the test split
    # a dataset without a val split cannot select a model: the test split is not used instead
    no_val = tmp_path / "no_val"
    shutil.copytree(shards[0], no_val)
    manifest = read_manifest(no_val)
    for e in manifest["objects"]:
        e["split"] = "test" if e["split"] == "val" else e["split"]
    write_manifest(no_val, {k: v for k, v in manifest.items() if k != "manifest_id"})
    with pytest.raises(TrainingError, match="val split"):
        validation_objects([no_val], 2, views=1)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.slow
def test_family_builders_give_closed_meshes_for_many_seeds(family):
    """A generation run stops at the first object that is not closed (superquadrics built as a
    convex hull of surface points were open for 31 of 150 seeds)."""
    from gpnet_ros.objects.families import FAMILY_BUILDERS
    from gpnet_ros.objects.procedural import category_rng

    bad = [seed for seed in range(60) if not is_solid(FAMILY_BUILDERS[family](category_rng(family, seed))[0])]
    assert bad == []


@pytest.mark.slow
def test_eval_cli_takes_several_shards_and_a_val_split(shards, tmp_path):
    from cli_runs import gpnet, run

    out = tmp_path / "eval"
    r = run(gpnet("eval", "--planner", "antipodal", "--data", *shards, "--split", "val", "--views", "1",
                  "--no-sim", "--max-objects", "2", "--out", out))
    assert r.returncode == 0, r.stderr
    results = json.loads((out / "results.json").read_text())
    assert "split val (2 objects)" in (out / "table.md").read_text()
    assert len(results["objects"]) == 2 and results["planners"]["antipodal"]["counts"]["objects"] == 2
    bad = run(gpnet("eval", "--planner", "gpnet_naive", "--data", shards[0], "--naive-model", tmp_path / "none.pt",
                    "--out", out))
    assert bad.returncode == 2 and "--naive-model" in bad.stderr
    none = run(gpnet("eval", "--planner", "antipodal", "--data", shards[1], "--split", "test", "--out", out))
    assert none.returncode == 2 and "no objects in split 'test'" in none.stderr
    # two GPNet checkpoints side by side on the same views (--checkpoint NAME=PATH)
    v2 = Path(__file__).resolve().parents[1] / "models" / "gpnet.pt"  # GPNet v2
    both = run(gpnet("eval", "--planner", "gpnet", "--checkpoint", f"gpnet_v2={v2}", "--checkpoint", f"v2_c64={v2}",
                     "--contacts", "v2_c64=64", "--data", shards[0], "--split", "val", "--views", "1", "--no-sim",
                     "--max-objects", "1", "--out", tmp_path / "two"))
    assert both.returncode == 0, both.stderr
    planners = json.loads((tmp_path / "two" / "results.json").read_text())["planners"]
    assert set(planners) == {"gpnet", "gpnet_v2", "v2_c64"}
    assert planners["v2_c64"]["config"]["num_contacts"] == 64 and planners["gpnet_v2"]["config"]["num_contacts"] is None
    # gpnet compare pairs planners of the same views, in one run or across runs of the same objects
    two = tmp_path / "two" / "results.json"
    same = run(gpnet("compare", f"{two}:gpnet", f"{two}:gpnet_v2", "--metric", "rule_success"))
    assert same.returncode == 0, same.stderr
    assert "resolution" in same.stdout and "| +0.000 | [+0.000, +0.000] | 0.000 | 1 | 1 |" in same.stdout
    other = run(gpnet("compare", f"{out / 'results.json'}:antipodal", f"{two}:gpnet", "--metric", "rule_success"))
    assert other.returncode == 2 and "other objects" in other.stderr
    missing = run(gpnet("compare", f"{out / 'results.json'}:gpnet", f"{out / 'results.json'}:antipodal"))
    assert missing.returncode == 2 and "no planner 'gpnet'" in missing.stderr
    wrong = run(gpnet("eval", "--checkpoint", f"gpnet_v2={v2}", "--contacts", "other=64", "--data", shards[0],
                      "--out", out))
    assert wrong.returncode == 2 and "--contacts wants NAME=N" in wrong.stderr
    clash = run(gpnet("eval", "--checkpoint", f"gpnet={v2}", "--data", shards[0], "--out", out))
    assert clash.returncode == 2 and "--checkpoint" in clash.stderr


@pytest.mark.slow
def test_data_objects_refuses_pybullet_data_models_and_reserved_ranges(tmp_path):
    import pybullet_data
    from cli_runs import gpnet, run

    mug = Path(pybullet_data.getDataPath()) / "objects" / "mug.urdf"
    r = run(gpnet("data", "objects", "--out", tmp_path / "o", "--per-category", "1", "--categories", "cuboid",
                  "--from-file", mug))
    assert r.returncode == 2 and "evaluation-only" in r.stderr
    assert not list((tmp_path / "o").glob("*.json"))  # refused before any object was written
    r = run(gpnet("data", "objects", "--out", tmp_path / "o", "--per-category", "0", "--random-urdfs", "390-410"))
    assert r.returncode == 2 and "reserved" in r.stderr
    assert not list((tmp_path / "o").glob("*.json"))
