"""Dataset generation end to end on a tiny seeded object set: storage, resume (also after
SIGKILL), corruption found and repaired, generation on a local Ray cluster, manifest, inspect."""
from __future__ import annotations

import dataclasses
import fcntl
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from cli_runs import REPO, free_port, gpnet, kill_when, run

from gpnet_ros.core.trial_label import TrialLabel
from gpnet_ros.data.generate import GenerateConfig, generate_dataset
from gpnet_ros.data.inspect import describe_record, draw_record
from gpnet_ros.data.storage import DatasetError, read_manifest, read_record, split_objects, verify_dataset
from gpnet_ros.objects.procedural import generate_objects
from gpnet_ros.sim.trial import TRIAL_RESET

CONFIG = GenerateConfig(grasps_per_object=60, views=3, seed=3)
# the same parameters on the command line (the others are the CLI's defaults = GenerateConfig's)
CLI_CONFIG = ("--grasps-per-object", "60", "--views", "3", "--seed", "3")
# The manifest records each object file's path relative to the dataset folder, so runs compared
# here write to folders at the same depth as full_run's (tmp_path, not a subfolder of it).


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


@pytest.mark.slow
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
        # every trial ran at one of the depths tried; candidates that collided at all of them
        # never reached a trial (only rare contact jitter in the physics makes one)
        depths = np.arange(0.0, CONFIG.max_depth + 1e-9, CONFIG.depth_step)
        assert np.all(np.abs(a["grasp_depths"][:, None] - depths[None]).min(axis=1) < 1e-6)
        assert np.mean(a["grasp_labels"] == TrialLabel.COLLISION) < 0.02
        assert np.all((a["grasp_scores"] == -1) | (a["grasp_scores"] > 0))
        assert rec.num_views == CONFIG.views
        for v in range(rec.num_views):
            pts = rec.view(v)
            assert len(pts) > 50
            assert pts[:, 2].min() > -0.003, "views are in the object frame: nothing under the table"
        assert np.all(a["grasp_contacts1"][:, 2] >= CONFIG.min_contact_height - 1e-6)


@pytest.mark.slow
def test_interrupted_generation_resumes_to_the_same_manifest(objects_dir, full_run, tmp_path):
    _, manifest = full_run
    partial = generate_dataset(objects_dir, tmp_path, CONFIG, workers=1, progress=False, limit=1)
    assert partial == {}  # stopped early: no manifest yet
    assert len(list((tmp_path / "grasps").glob("*.npz"))) == 1
    (tmp_path / "grasps" / ".stray.npz.tmp").write_bytes(b"half a file")  # an interrupted write
    resumed = generate_dataset(objects_dir, tmp_path, CONFIG, workers=1, progress=False)
    assert resumed["manifest_id"] == manifest["manifest_id"]
    assert json.dumps(resumed["objects"], sort_keys=True) == json.dumps(manifest["objects"], sort_keys=True)


@pytest.mark.slow
def test_killed_generation_resumes_to_the_same_manifest(objects_dir, full_run, tmp_path):
    """`gpnet data generate` killed with SIGKILL once the first object file exists (the second
    object is then being generated), then run again: the manifest of an uninterrupted run."""
    _, manifest = full_run
    grasps = tmp_path / "grasps"
    kill_when(gpnet("data", "generate", "--objects", objects_dir, "--out", tmp_path, "--workers", "1", *CLI_CONFIG),
              lambda: grasps.is_dir() and len(list(grasps.glob("*.npz"))) >= 1)
    assert len(list(grasps.glob("*.npz"))) < 3 and not (tmp_path / "manifest.json").exists()
    rerun = run(gpnet("data", "generate", "--objects", objects_dir, "--out", tmp_path, "--workers", "1", *CLI_CONFIG))
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    assert f"manifest id {manifest['manifest_id']}" in rerun.stdout
    assert read_manifest(tmp_path)["manifest_id"] == manifest["manifest_id"]
    assert not list(tmp_path.rglob("*.tmp"))


def _rewrite_npz(path, **changes) -> None:
    """Replace some arrays of an object file: still a readable record, but not the generated one."""
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    path.write_bytes(buf.getvalue())


@pytest.mark.slow
def test_verify_finds_damaged_files_and_the_next_run_regenerates_them(objects_dir, full_run, tmp_path):
    """A truncated file and a readable but altered one: `gpnet data verify` names both (exit 1),
    `gpnet data generate` regenerates exactly those two, and the dataset verifies again."""
    out, manifest = full_run
    copy = tmp_path
    shutil.copytree(out, copy, dirs_exist_ok=True)
    truncated, altered, intact = (copy / e["file"] for e in manifest["objects"])
    original = {p.name: p.read_bytes() for p in (truncated, altered, intact)}
    truncated.write_bytes(original[truncated.name][: len(original[truncated.name]) // 2])
    with np.load(altered) as z:
        labels = z["grasp_labels"].copy()
    labels[0] = (labels[0] + 1) % 4
    _rewrite_npz(altered, grasp_labels=labels)
    intact_mtime = intact.stat().st_mtime_ns

    verify = run(gpnet("data", "verify", copy))
    assert verify.returncode == 1, verify.stdout
    assert truncated.name in verify.stdout and altered.name in verify.stdout and intact.name not in verify.stdout
    assert "2 problem(s)" in verify.stdout

    rerun = run(gpnet("data", "generate", "--objects", objects_dir, "--out", copy, "--workers", "1", *CLI_CONFIG))
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    assert rerun.stderr.count("regenerating it") == 2, rerun.stderr[-3000:]
    assert read_manifest(copy)["manifest_id"] == manifest["manifest_id"]
    assert {p.name: p.read_bytes() for p in (truncated, altered, intact)} == original
    assert intact.stat().st_mtime_ns == intact_mtime, "an intact file was generated again"
    verify = run(gpnet("data", "verify", copy))
    assert verify.returncode == 0 and verify.stdout.strip().endswith("OK"), verify.stdout


@pytest.mark.slow
def test_generation_refuses_a_folder_of_other_parameters_or_in_use(objects_dir, full_run, tmp_path):
    out, _ = full_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    def state():  # every file but the lock, which each attempt opens
        return sorted((p.name, p.stat().st_mtime_ns) for p in copy.rglob("*") if p.name != ".generate.lock")

    before = state()
    with pytest.raises(DatasetError, match=r"other parameters \(seed differ"):
        generate_dataset(objects_dir, copy, dataclasses.replace(CONFIG, seed=4), workers=1, progress=False)
    rc = run(gpnet("data", "generate", "--objects", objects_dir, "--out", copy, "--views", "4", "--seed", "3",
                   "--grasps-per-object", "60"))
    assert rc.returncode == 2 and "other parameters (views differ)" in rc.stderr
    # a folder begun before the trial reset was recorded (TRIAL_RESET 1) is not resumed either
    older = tmp_path / "older"
    shutil.copytree(out, older)
    record = json.loads((older / "generate_config.json").read_text())
    assert record["trial_reset"] == TRIAL_RESET
    assert json.loads((older / "manifest.json").read_text())["generator"]["trial_reset"] == TRIAL_RESET
    (older / "generate_config.json").write_text(json.dumps({k: v for k, v in record.items() if k != "trial_reset"}))
    with pytest.raises(DatasetError, match=r"other parameters \(trial_reset differ"):
        generate_dataset(objects_dir, older, CONFIG, workers=1, progress=False)
    with open(copy / ".generate.lock", "w") as lock:  # as a running generation holds it
        fcntl.flock(lock, fcntl.LOCK_EX)
        with pytest.raises(DatasetError, match="another `gpnet data generate` is writing"):
            generate_dataset(objects_dir, copy, CONFIG, workers=1, progress=False)
    assert state() == before


# Ray kept on this machine: no usage report, and ray's switch for a loopback-only cluster (without
# it ray replaces `--node-ip-address 127.0.0.1` by the machine's outward address).
RAY_ENV = {"RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}


@pytest.fixture
def ray_cluster():
    """A Ray cluster on 127.0.0.1: the head and 2 worker processes (``--num-cpus 2``), every
    port it listens on chosen free; ``ray stop`` at the end. Yields its address."""
    ray = str(Path(sys.executable).parent / "ray")
    temp = tempfile.mkdtemp(prefix="gpnet_ray_", dir="/tmp")  # short: ray's socket paths have a length limit
    env = {**os.environ, **RAY_ENV}
    port = free_port()
    try:
        started = subprocess.run(
            [ray, "start", "--head", "--port", str(port), "--node-ip-address", "127.0.0.1", "--num-cpus", "2",
             "--include-dashboard=false", "--dashboard-port", str(free_port()),
             "--dashboard-agent-listen-port", str(free_port()), "--disable-usage-stats", "--temp-dir", temp],
            env=env, capture_output=True, text=True, timeout=180)
        assert started.returncode == 0, started.stdout[-3000:] + started.stderr[-3000:]
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([ray, "stop", "--grace-period", "10"], env=env, capture_output=True, timeout=180)
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.slow
def test_generation_on_a_local_ray_cluster_gives_the_same_manifest(objects_dir, full_run, ray_cluster, tmp_path):
    """`gpnet data generate --ray ADDRESS`: every object generated by a Ray worker process (not
    the command's own), and the manifest of the local run."""
    _, manifest = full_run
    # (--workers 1: without Ray the objects would be made in the command's own process)
    proc = subprocess.Popen(gpnet("data", "generate", "--objects", objects_dir, "--out", tmp_path, "--ray", ray_cluster,
                                  *CLI_CONFIG, "--workers", "1"), cwd=REPO, env={**os.environ, **RAY_ENV}, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr[-3000:]
    assert read_manifest(tmp_path)["manifest_id"] == manifest["manifest_id"]
    rows = [json.loads(line) for line in (tmp_path / "generation_log.jsonl").read_text().splitlines()]
    assert len(rows) == 3 and all(r["pid"] != proc.pid for r in rows)
    bad = run(gpnet("data", "generate", "--objects", objects_dir, "--out", tmp_path / "x", "--ray",
                    f"127.0.0.1:{free_port()}", *CLI_CONFIG), env=RAY_ENV)
    assert bad.returncode == 2 and "cannot connect to the Ray cluster" in bad.stderr, bad.stderr[-3000:]


@pytest.mark.slow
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


@pytest.mark.slow
def test_inspect_summary_and_png(full_run, tmp_path):
    out, manifest = full_run
    rec = read_record(out / manifest["objects"][0]["file"])
    text = describe_record(rec)
    assert rec.object_info["name"] in text and "success" in text
    png = draw_record(rec, tmp_path / "x.png")
    assert png.stat().st_size > 10_000


@pytest.mark.slow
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
    assert a["config"]["trial_reset"] == TRIAL_RESET   # gpnet compare pairs only runs of the same trials
    sim = a["planners"]["random"]["overall"]["sim_success"]
    assert set(sim) == {10, 30, 50, 100} and all(0.0 <= v <= 1.0 for v in sim.values())
    paths = write_report(a, tmp_path, "test")
    assert "| random |" in paths["table"].read_text()
    assert paths["plot"].stat().st_size > 5000
    with pytest.raises(ValueError, match="no objects in split 'test'"):
        dataset_objects(out, "test")


@pytest.mark.slow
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


@pytest.mark.slow
def test_a_category_opening_labels_bowl_rim_pinches_as_the_executor_opens(tmp_path):
    """``open_width_by_category``: a bowl's grasps trialled with the jaws opened to the full
    stroke (as the executor and the evaluation open them) instead of width + margin: the depth
    search and the trials see the wide-open inner finger, so the bowl's labels change; another
    category's do not. A config without the map stores no key (the manifests of older sets read
    back unchanged)."""
    from gpnet_ros.data.generate import generate_object_arrays
    from gpnet_ros.gripper.spec import STROKE

    objects = tmp_path / "objects"
    generate_objects(objects, 1, seed=0, categories=("bowl", "soda_can"))
    base = GenerateConfig(grasps_per_object=40, views=0, seed=3)
    stroke = dataclasses.replace(base, open_width_by_category={"bowl": STROKE})
    assert "open_width_by_category" not in base.to_dict() and stroke.to_dict()["open_width_by_category"]
    assert stroke.trial_for("bowl").open_width == STROKE and stroke.trial_for("mug") == base.trial
    for path in sorted(objects.glob("*.json")):
        plain, _ = generate_object_arrays(path, base)
        opened, _ = generate_object_arrays(path, stroke)
        same = all(np.array_equal(plain[k], opened[k]) for k in ("grasp_centres", "grasp_depths", "grasp_labels"))
        assert same == ("bowl" not in path.name), path.name
