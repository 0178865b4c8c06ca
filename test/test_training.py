"""`gpnet_ros.training.train.train` end to end on a tiny seeded dataset: checkpoints, history,
curves, validation, resume (also after SIGKILL), fine-tuning from --init, the tiny-weight
zeroing, and DDP with torchrun (2 processes, gloo on CPU)."""
from __future__ import annotations

import fcntl
import json
import sys
from dataclasses import asdict, replace
from pathlib import Path

import pytest
import torch
import yaml
from cli_runs import free_port, gpnet, kill_when, run

from gpnet_ros.data.generate import GenerateConfig, generate_dataset
from gpnet_ros.model.checkpoint import load_model, read_checkpoint, save_checkpoint
from gpnet_ros.model.gpnet import GPNet, GPNetConfig
from gpnet_ros.model.pointnet2 import PointNet2Config
from gpnet_ros.model.tiny_weights import TINY
from gpnet_ros.objects.procedural import generate_objects
from gpnet_ros.training.train import train
from gpnet_ros.training.train_config import TrainConfig, TrainingError, load_config

SMALL = GPNetConfig(num_points=256, neighbours=16, neighbour_stride=1, direction_bins=0, local_dim=32, head_hidden=32,
                    backbone=PointNet2Config(npoints=(64, 16), radii=((0.1, 0.2), (0.3, 0.6)),
                                             nsamples=((8, 16), (8, 16)),
                                             sa_mlps=(((16, 32), (16, 32)), ((32, 64), (32, 64))),
                                             fp_mlps=((32, 32), (64, 64))))
CONFIG = TrainConfig(steps=4, batch_size=2, num_contacts=32, num_ap=60, num_reg=32, checkpoint_every=2, val_every=2,
                     val_objects=1, val_views=1, threads=1)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Three soda cans and three cuboids: one train, one val and one test object of each."""
    objects = tmp_path_factory.mktemp("objects")
    generate_objects(objects, 3, seed=0, categories=("soda_can", "cuboid"))
    out = tmp_path_factory.mktemp("data")
    generate_dataset(objects, out, GenerateConfig(grasps_per_object=60, views=2, seed=3), workers=1, progress=False)
    return out


def _tiny_count(state_dict) -> int:
    return sum(int(((v.abs() < TINY) & (v != 0)).sum()) for v in state_dict.values() if v.is_floating_point())


@pytest.mark.slow
def test_train_writes_checkpoints_and_resumes(dataset, tmp_path):
    out = tmp_path / "run"
    best = train(dataset, out, SMALL, CONFIG, progress=False)
    assert {"last.pt", "best.pt", "history.jsonl", "curves.png"} <= {p.name for p in out.iterdir()}
    last = read_checkpoint(out / "last.pt")
    assert last["step"] == 4 and last["config"] == SMALL.to_dict() and "manifest_id" in last["dataset"]
    assert best["step"] in (2, 4) and 0.0 <= best["success@10"] <= 1.0
    rows = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "total" in r] == [0, 1, 2, 3]
    assert [r["step"] for r in rows if "success@10" in r] == [2, 4]
    # resume to 6 steps: the 4 done steps are kept, not redone
    train(dataset, out, SMALL, replace(CONFIG, steps=6), resume=True, progress=False)
    rows = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "total" in r] == list(range(6))
    assert read_checkpoint(out / "last.pt")["step"] == 6
    with pytest.raises(ValueError, match="another model config"):
        train(dataset, out, replace(SMALL, naive=True), CONFIG, resume=True, progress=False)


@pytest.mark.slow
def test_a_pruned_run_is_small_and_resumes(dataset, tmp_path, caplog):
    """gpnet_ros.training.prune: last.pt without the optimiser (what a commit carries), best.pt
    and the history; training resumes from it at its step, the weights as they were."""
    from gpnet_ros.training.prune import main as prune

    out, kept = tmp_path / "run", tmp_path / "kept"
    train(dataset, out, SMALL, CONFIG, progress=False)
    assert prune([str(out), str(kept)]) == 0
    assert {p.name for p in kept.iterdir()} == {"last.pt", "best.pt", "history.jsonl"}
    full, pruned = read_checkpoint(out / "last.pt"), read_checkpoint(kept / "last.pt")
    assert "optimizer" in full and "optimizer" not in pruned and pruned["step"] == full["step"] == 4
    assert (kept / "last.pt").stat().st_size < 0.6 * (out / "last.pt").stat().st_size
    assert all(torch.equal(full["state_dict"][k], v) for k, v in pruned["state_dict"].items())
    with caplog.at_level("WARNING"):
        train(dataset, kept, SMALL, replace(CONFIG, steps=6), resume=True, progress=False)
    assert "no optimiser state" in caplog.text and read_checkpoint(kept / "last.pt")["step"] == 6
    rows = [json.loads(line) for line in (kept / "history.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows if "total" in r] == list(range(6))
    assert prune([str(out)]) == 2   # usage


@pytest.mark.slow
def test_training_stops_when_validation_stops_improving(dataset, tmp_path):
    """patience=1: the first validation sets the best, the next one that is not better stops the
    run (its last.pt says so), and resuming it does not train on."""
    out = tmp_path / "run"
    config = replace(CONFIG, steps=10, val_every=1, checkpoint_every=5, patience=1, select_on="coverage@100")
    best = train(dataset, out, SMALL, config, progress=False)
    last = read_checkpoint(out / "last.pt")
    assert last["stopped_early"] and last["step"] < 10 and best["step"] == last["step"] - 1
    train(dataset, out, SMALL, config, resume=True, progress=False)
    assert read_checkpoint(out / "last.pt")["step"] == last["step"]
    # more patience: the resumed run goes on
    train(dataset, out, SMALL, replace(config, patience=3), resume=True, progress=False)
    assert read_checkpoint(out / "last.pt")["step"] > last["step"]
    with pytest.raises(ValueError, match="select_on"):
        train(dataset, tmp_path / "x", SMALL, replace(config, select_on="sim_success@10"), progress=False)


@pytest.mark.slow
def test_fine_tuning_zeroes_tiny_weights(dataset, tmp_path):
    """A model whose weights include subnormal-prone ones (as Adam's coupled decay leaves them)
    comes out of every training step without them."""
    torch.manual_seed(0)
    model = GPNet(SMALL)
    with torch.no_grad():
        for p in model.parameters():
            p.view(-1)[::3] = 1e-37
    assert _tiny_count(model.state_dict()) > 1000
    init = save_checkpoint(tmp_path / "init.pt", model, {})
    train(dataset, tmp_path / "ft", SMALL, replace(CONFIG, steps=2), init=init, progress=False)
    tuned = read_checkpoint(tmp_path / "ft" / "last.pt")
    assert tuned["init_from"]["path"] == str(init) and _tiny_count(tuned["state_dict"]) == 0


@pytest.mark.slow
def test_init_from_another_config_with_the_same_weights(dataset, tmp_path, caplog):
    """--init takes a checkpoint whose config differs only where there are no weights (points,
    centroids, neighbourhoods: a cheaper network fine-tuned from a dearer one), says what
    changed and records the old config; other widths are an error that names the weights."""
    torch.manual_seed(0)
    init = save_checkpoint(tmp_path / "init.pt", GPNet(SMALL), {})
    cheaper = replace(SMALL, num_points=128, neighbours=8,
                      backbone=replace(SMALL.backbone, npoints=(32, 8)))
    with caplog.at_level("INFO"):
        train(dataset, tmp_path / "ft", cheaper, replace(CONFIG, steps=1), init=init, progress=False)
    assert "num_points: 256 -> 128" in caplog.text and "backbone.npoints: (64, 16) -> (32, 8)" in caplog.text
    tuned = read_checkpoint(tmp_path / "ft" / "last.pt")
    assert tuned["config"] == cheaper.to_dict() and tuned["init_from"]["config"] == SMALL.to_dict()
    with pytest.raises(ValueError, match="do not fit the model config.*other shapes"):
        train(dataset, tmp_path / "ft2", replace(SMALL, local_dim=16), CONFIG, init=init, progress=False)


def _write_config(path, model: GPNetConfig, config: TrainConfig):
    """The YAML that `gpnet train --config` reads, for these configs."""
    path.write_text(yaml.safe_dump({"model": json.loads(json.dumps(model.to_dict())), "train": asdict(config)}))
    return path


def _history(path) -> list[dict]:
    """history.jsonl's complete rows (a line being written when the file is read is skipped)."""
    rows = []
    for line in path.read_text().splitlines() if path.is_file() else []:
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            pass
    return rows


def _timeless(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "elapsed_s"} for r in rows]


KILL = replace(CONFIG, steps=8, checkpoint_every=3, val_every=100)  # validation at the end only


@pytest.mark.slow
def test_killed_training_resumes_with_each_row_once(dataset, tmp_path):
    """`gpnet train` killed with SIGKILL once the row of step 4 is written (rows 3 and 4 are then
    past the last checkpoint, of step 3; steps 5-7 and the checkpoint of step 6 are still to come)
    and resumed: the history of an uninterrupted run, row for row, each step once, and the same
    final weights."""
    ref = tmp_path / "ref"
    train(dataset, ref, SMALL, KILL, progress=False)
    cfg = _write_config(tmp_path / "cfg.yaml", SMALL, KILL)
    out = tmp_path / "run"
    hist = out / "history.jsonl"
    kill_when(gpnet("train", "--data", dataset, "--config", cfg, "--out", out),
              lambda: any(r["step"] == 4 and "total" in r for r in _history(hist)))
    ckpt = read_checkpoint(out / "last.pt")["step"]
    written = [r["step"] for r in _history(hist) if "total" in r]
    assert ckpt < KILL.steps and max(written) >= ckpt, "rows past the checkpoint, for the resume to drop"

    resumed = run(gpnet("train", "--data", dataset, "--config", cfg, "--out", out, "--resume"))
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f"resumed from {out / 'last.pt'} at step {ckpt}" in resumed.stderr
    rows = _history(hist)
    assert len(rows) == len(hist.read_text().splitlines())
    assert [r["step"] for r in rows if "total" in r] == list(range(KILL.steps))
    assert [r["step"] for r in rows if "success@10" in r] == [KILL.steps]
    assert _timeless(rows) == _timeless(_history(ref / "history.jsonl"))
    model, payload = load_model(out / "last.pt")
    assert payload["step"] == KILL.steps
    expected = read_checkpoint(ref / "last.pt")["state_dict"]
    assert all(torch.equal(v, expected[k]) for k, v in payload["state_dict"].items())
    assert not list(out.glob(".*.tmp"))


@pytest.mark.slow
def test_history_rows_past_the_checkpoint_are_dropped_on_resume(dataset, tmp_path):
    """What a kill can leave: rows of steps the checkpoint does not cover, a validation row of
    a later step and a half-written last line. Resuming keeps only the covered rows."""
    out = tmp_path / "run"
    train(dataset, out, SMALL, replace(CONFIG, steps=2), progress=False)  # checkpoint and validation at 2
    hist = out / "history.jsonl"
    rows = _history(hist)
    stale = [{"step": 2, "total": 9.0}, {"step": 3, "total": 9.0}, {"step": 4, "success@10": 0.5}]
    hist.write_text("".join(json.dumps(r) + "\n" for r in rows + stale) + '{"step": 4, "tot')
    train(dataset, out, SMALL, CONFIG, resume=True, progress=False)
    after = _history(hist)
    assert [r["step"] for r in after if "total" in r] == [0, 1, 2, 3]
    assert [r["step"] for r in after if "success@10" in r] == [2, 4]
    assert all(r.get("total") != 9.0 and r.get("success@10") != 0.5 for r in after)
    assert after[:len(rows)] == rows


@pytest.mark.slow
def test_a_busy_run_folder_or_an_uneven_batch_split_is_refused(dataset, tmp_path, monkeypatch):
    out = tmp_path / "run"
    out.mkdir()
    with open(out / ".train.lock", "w") as lock:  # as a running `gpnet train` holds it
        fcntl.flock(lock, fcntl.LOCK_EX)
        with pytest.raises(TrainingError, match="another `gpnet train` is writing"):
            train(dataset, out, SMALL, CONFIG, progress=False)
    monkeypatch.setenv("WORLD_SIZE", "3")  # as torchrun --nproc_per_node 3 sets it
    with pytest.raises(ValueError, match="batch_size 2 is not a multiple of the 3 processes"):
        train(dataset, out, SMALL, CONFIG, progress=False)
    assert [p.name for p in out.iterdir()] == [".train.lock"]


# DDP against one process: both see the same 4 clouds a step (2 per process under DDP), start
# from the same weights and take the same Adam steps on the averaged gradient. What differs is
# float32 summation order (gradients averaged over processes, kernels over 2 clouds instead of
# 4): measured 1e-7 relative on the losses and 6e-8 on the weights after 3 steps. The bounds are
# far above that and far below a real fault: other clouds change the losses by percents (one
# process's 2 clouds alone: 4.5%), and stepping on one process's own gradient moves weights
# 6e-5 away from the global-batch run (the first steps' learning rates are 1e-5..3e-5).
DDP = replace(CONFIG, steps=3, batch_size=4, checkpoint_every=3, val_every=3)
DDP_LOSS_RTOL = 1e-4
DDP_WEIGHT_ATOL = 1e-5


@pytest.mark.slow
def test_torchrun_two_processes_match_one_over_the_same_global_batch(dataset, tmp_path):
    single = tmp_path / "single"
    train(dataset, single, SMALL, DDP, progress=False)
    out, logs = tmp_path / "ddp", tmp_path / "logs"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr", "127.0.0.1",
           "--master_port", str(free_port()), "--log-dir", str(logs), "--redirects", "3",
           "-m", "gpnet_ros.cli.main", "train", "--data", str(dataset), "--out", str(out),
           "--config", str(_write_config(tmp_path / "cfg.yaml", SMALL, DDP))]
    res = run(cmd, env={"GLOO_SOCKET_IFNAME": "lo"}, timeout=280)  # gloo on the loopback interface only
    rank_log = {(p.parent.name, p.name): p.read_text() for p in logs.rglob("*.log")}
    assert res.returncode == 0, res.stderr[-3000:] + str(rank_log)[-3000:]
    # both processes finished; rank 0 alone validated (and so wrote best.pt) and reported
    assert "best validation" in rank_log["0", "stdout.log"] and "rank 1: done" in rank_log["1", "stdout.log"]
    assert "step 3 validation" in rank_log["0", "stderr.log"] and "validation" not in rank_log["1", "stderr.log"]
    rows, ref = _history(out / "history.jsonl"), _history(single / "history.jsonl")
    assert [r["step"] for r in rows] == [r["step"] for r in ref] == [0, 1, 2, 3]  # each row once
    for r, s in zip(rows[:3], ref[:3], strict=True):
        for key in ("total", "ap", "reg", "cls"):
            assert r[key] == pytest.approx(s[key], rel=DDP_LOSS_RTOL), (r["step"], key)
    last = read_checkpoint(out / "last.pt")
    assert last["step"] == 3 and last["world_size"] == 2
    expected = read_checkpoint(single / "last.pt")["state_dict"]
    worst = max(float((v - expected[k]).abs().max()) for k, v in last["state_dict"].items() if v.is_floating_point())
    assert worst <= DDP_WEIGHT_ATOL
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == \
        ["best.pt", "curves.png", "history.jsonl", "last.pt"]
    # resumed under torchrun: both processes go on from the checkpoint, each row once
    res = run(cmd + ["--resume", "--steps", "4"], env={"GLOO_SOCKET_IFNAME": "lo"}, timeout=280)
    assert res.returncode == 0, res.stderr[-3000:]
    rows = _history(out / "history.jsonl")
    assert [r["step"] for r in rows if "total" in r] == [0, 1, 2, 3]
    assert [r["step"] for r in rows if "success@10" in r] == [3, 4]
    assert read_checkpoint(out / "last.pt")["step"] == 4


def test_a_config_file_changes_only_the_backbone_fields_it_names():
    """config/gpnet_v3.yaml names backbone.npoints alone: the widths stay the default's, so the
    shipped v2 weights fit it (its --init)."""
    from pathlib import Path

    from gpnet_ros.model.checkpoint import load_model
    from gpnet_ros.training.train_config import load_config

    root = Path(__file__).resolve().parents[1]
    model_config, train_config = load_config(root / "config" / "gpnet_v3.yaml")
    assert model_config.backbone.npoints == (128, 32, 8, 2) and model_config.num_points == 512
    assert model_config.backbone.sa_mlps == GPNetConfig().backbone.sa_mlps
    v2, _ = load_model(root / "models" / "gpnet.pt")
    # the shipped file's contact head is left out by --init (it ranks contacts for its own weights)
    want = {k: tuple(v.shape) for k, v in v2.state_dict().items() if not k.startswith("contact_head.")}
    assert v2.contact_head is not None and len(want) < len(v2.state_dict())
    model = GPNet(model_config)
    assert {k: tuple(v.shape) for k, v in model.state_dict().items()} == want
    from gpnet_ros.training.checkpointing import _initialise

    record = _initialise(model, root / "models" / "gpnet.pt", model_config, torch.device("cpu"))
    assert torch.equal(model.backbone.sa[0].mlps[0][0].weight, v2.backbone.sa[0].mlps[0][0].weight)
    assert record["config"]["contact_head"] == v2.config.contact_head


def test_v2s_config_is_the_v2_network():
    """config/gpnet_v2s.yaml is the v2 network itself, fine-tuned: its model fields give v2's
    shapes (every config's keys: test_every_training_config_loads below)."""
    from gpnet_ros.model.checkpoint import load_model

    root = Path(__file__).resolve().parents[1]
    model_config, train_config = load_config(root / "config" / "gpnet_v2s.yaml")
    v2, _ = load_model(root / "models" / "gpnet.pt")
    assert model_config.num_points == v2.config.num_points == 1024
    assert model_config.backbone == v2.config.backbone and model_config.neighbours == v2.config.neighbours
    assert train_config.steps == 3000 and train_config.lr == 0.00025


@pytest.mark.slow
def test_derive_model_changes_only_the_contacts(tmp_path):
    """scripts/derive_model.py: the weights stay, the config's contacts change, and the file
    says where it came from (sha256) and why."""
    import hashlib
    import subprocess

    from gpnet_ros.model.checkpoint import load_model

    root = Path(__file__).resolve().parents[1]
    src, out = root / "models" / "gpnet.pt", tmp_path / "derived.pt"
    a, _ = load_model(src)
    other = "fps" if a.config.contact_sampling == "random" else "random"
    r = subprocess.run([sys.executable, str(root / "scripts" / "derive_model.py"), str(src), str(out),
                        "--contacts", "32", "--contact-sampling", other, "--contact-keep", "8", "--why", "a test"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    b, payload = load_model(out)
    assert b.config.contacts == 32 and a.config.contacts != 32
    assert b.config.contact_sampling == other and b.config.contact_keep == 8 != a.config.contact_keep
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True))
    assert payload["derived_from"]["sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
    assert payload["derived_from"]["changed"] == {"contacts": [a.config.contacts, 32],
                                                  "contact_sampling": [a.config.contact_sampling, other],
                                                  "contact_keep": [a.config.contact_keep, 8]}


TRAINING_FILES = sorted(p for p in (Path(__file__).resolve().parents[1] / "config").glob("*.yaml")
                        if set(yaml.safe_load(p.read_text()) or {}) <= {"model", "train"})


def test_there_are_training_configs():
    assert {p.stem for p in TRAINING_FILES} >= {"gpnet", "gpnet_v2", "gpnet_v4", "gpnet_v4_calibrated"}


@pytest.mark.parametrize("path", TRAINING_FILES, ids=lambda p: p.name)
def test_every_training_config_loads(path):
    """Each training file names only keys the code knows, and its cameras exist (load_config
    raises otherwise): a config beside a script is a command a newcomer will run."""
    model, config = load_config(path)
    assert model.num_points > 0 and config.steps > 0 and config.lr > 0
