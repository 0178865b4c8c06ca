"""Dataset generation end to end on a tiny seeded object set: storage, resume, manifest, inspect."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from gpnet_ros.data.generate import GenerateConfig, generate_dataset
from gpnet_ros.data.inspect import describe_record, draw_record
from gpnet_ros.data.storage import DatasetError, read_manifest, read_record, split_objects, verify_dataset
from gpnet_ros.objects.procedural import generate_objects
from gpnet_ros.sim.trial import TrialLabel

CONFIG = GenerateConfig(grasps_per_object=60, views=3, seed=3)


@pytest.fixture(scope="module")
def objects_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("objects")
    generate_objects(out, 1, seed=0, categories=("soda_can", "mug", "cuboid"))
    return out


@pytest.fixture(scope="module")
def full_run(objects_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    manifest = generate_dataset(objects_dir, out, CONFIG, workers=1, progress=False)
    return out, manifest


def test_record_contents_are_consistent(full_run):
    out, manifest = full_run
    assert manifest["counts"]["objects"] == 3
    for entry in manifest["objects"]:
        rec = read_record(out / entry["file"], entry["sha256"])
        a = rec.arrays
        k = rec.num_grasps
        assert k == entry["grasps"] <= CONFIG.grasps_per_object
        assert a["grasp_quats_xyzw"].shape == (k, 4) and a["grasp_contacts1"].shape == (k, 3)
        np.testing.assert_allclose(np.linalg.norm(a["grasp_quats_xyzw"], axis=1), 1.0, atol=1e-5)
        # centre is the contacts' midpoint and width their distance (object frame)
        np.testing.assert_allclose(0.5 * (a["grasp_contacts1"] + a["grasp_contacts2"]), a["grasp_centres"], atol=1e-5)
        np.testing.assert_allclose(np.linalg.norm(a["grasp_contacts2"] - a["grasp_contacts1"], axis=1),
                                   a["grasp_widths"], atol=1e-5)
        assert set(np.unique(a["grasp_labels"])) <= {int(v) for v in TrialLabel}
        assert np.all((a["grasp_scores"] == -1) | (a["grasp_scores"] > 0))
        assert rec.num_views == CONFIG.views
        for v in range(rec.num_views):
            pts = rec.view(v)
            assert len(pts) > 50
            assert pts[:, 2].min() > -0.003, "views are in the object frame: nothing under the table"
        assert np.all(a["grasp_contacts1"][:, 2] >= CONFIG.min_contact_height - 1e-6)


def test_interrupted_generation_resumes_to_the_same_manifest(objects_dir, full_run, tmp_path):
    _, manifest = full_run
    partial = generate_dataset(objects_dir, tmp_path, CONFIG, workers=1, progress=False, limit=1)
    assert partial == {}  # stopped early: no manifest yet
    assert len(list((tmp_path / "grasps").glob("*.npz"))) == 1
    (tmp_path / "grasps" / ".stray.npz.tmp").write_bytes(b"half a file")  # an interrupted write
    resumed = generate_dataset(objects_dir, tmp_path, CONFIG, workers=1, progress=False)
    assert resumed["manifest_id"] == manifest["manifest_id"]
    assert json.dumps(resumed["objects"], sort_keys=True) == json.dumps(manifest["objects"], sort_keys=True)


def test_corrupt_file_is_detected_and_named(full_run, tmp_path):
    out, manifest = full_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    assert verify_dataset(copy) == []
    victim = copy / manifest["objects"][0]["file"]
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    problems = verify_dataset(copy)
    assert len(problems) == 1 and victim.name in problems[0]
    with pytest.raises(DatasetError, match=victim.name):
        read_record(victim, manifest["objects"][0]["sha256"])
    victim.write_bytes(b"")
    with pytest.raises(DatasetError, match="cannot be read"):
        read_record(victim)
    (copy / "manifest.json").unlink()
    with pytest.raises(DatasetError, match="manifest.json is missing"):
        read_manifest(copy)


def test_split_is_by_object_seeded_and_stratified():
    names = {"mug": [f"mug_{i}" for i in range(10)], "bowl": [f"bowl_{i}" for i in range(5)]}
    a = split_objects(names, 0.2, seed=1)
    assert a == split_objects(names, 0.2, seed=1)
    assert sum(v == "test" for k, v in a.items() if k.startswith("mug")) == 2
    assert sum(v == "test" for k, v in a.items() if k.startswith("bowl")) == 1
    assert a != split_objects(names, 0.2, seed=2)


def test_inspect_summary_and_png(full_run, tmp_path):
    out, manifest = full_run
    rec = read_record(out / manifest["objects"][0]["file"])
    text = describe_record(rec)
    assert rec.object_info["name"] in text and "success" in text
    png = draw_record(rec, tmp_path / "x.png")
    assert png.stat().st_size > 10_000


def test_harness_on_the_dataset_is_deterministic_and_writes_its_report(full_run, tmp_path):
    from gpnet_ros.eval.harness import EvalConfig, dataset_objects, evaluate
    from gpnet_ros.eval.report import write_report
    from gpnet_ros.planning.random_planner import RandomPlanner

    out, _ = full_run
    objects = dataset_objects(out, "train", views=2)
    assert len(objects) == 3 and all(len(o.views) == 2 for o in objects)
    config = EvalConfig(views_per_object=2, max_grasps=10, seed=1)
    a = evaluate({"random": RandomPlanner()}, objects, config, progress=False)
    b = evaluate({"random": RandomPlanner()}, objects, config, progress=False)
    assert a["planners"]["random"]["overall"] == b["planners"]["random"]["overall"]
    assert a["planners"]["random"]["counts"]["views"] == 6
    sim = a["planners"]["random"]["overall"]["sim_success"]
    assert set(sim) == {10, 30, 50, 100} and all(0.0 <= v <= 1.0 for v in sim.values())
    paths = write_report(a, tmp_path, "test")
    assert "| random |" in paths["table"].read_text()
    assert paths["plot"].stat().st_size > 5000
    with pytest.raises(ValueError, match="no objects in split 'test'"):
        dataset_objects(out, "test")


def test_harness_reports_graspable_objects_apart(full_run, tmp_path):
    """An object whose ground truth has no positive is left out of ``overall_graspable`` (not
    out of ``overall``), and the table names it."""
    import dataclasses

    from gpnet_ros.eval.harness import EvalConfig, dataset_objects, evaluate
    from gpnet_ros.eval.report import markdown_table
    from gpnet_ros.planning.random_planner import RandomPlanner

    out, _ = full_run
    objects = dataset_objects(out, "train", views=1)
    objects[0] = dataclasses.replace(objects[0], gt_centres=objects[0].gt_centres[:0],
                                     gt_rotations=objects[0].gt_rotations[:0])
    res = evaluate({"random": RandomPlanner()}, objects, EvalConfig(views_per_object=1, max_grasps=10, sim=False),
                   progress=False)
    r = res["planners"]["random"]
    rows = [r["per_object"][o.name]["rule_success"][10] for o in objects]
    assert rows[0] == 0.0
    assert r["overall"]["rule_success"][10] == pytest.approx(np.mean(rows))
    assert r["overall_graspable"]["rule_success"][10] == pytest.approx(np.mean(rows[1:]))
    table = markdown_table(res)
    assert f"without the 1 whose ground truth has no positive ({objects[0].name};" in table
