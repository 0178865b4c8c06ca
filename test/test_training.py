"""`gpnet_ros.model.train.train` end to end on a tiny seeded dataset: checkpoints, history,
curves, validation, resume, fine-tuning from --init, and the tiny-weight zeroing."""
from __future__ import annotations

import json
from dataclasses import replace

import pytest
import torch

from gpnet_ros.data.generate import GenerateConfig, generate_dataset
from gpnet_ros.model.checkpoint import read_checkpoint, save_checkpoint
from gpnet_ros.model.gpnet import GPNet, GPNetConfig
from gpnet_ros.model.pointnet2 import PointNet2Config
from gpnet_ros.model.tiny_weights import TINY
from gpnet_ros.model.train import TrainConfig, train
from gpnet_ros.objects.procedural import generate_objects

SMALL = GPNetConfig(num_points=256, neighbours=16, local_dim=32, head_hidden=32,
                    backbone=PointNet2Config(npoints=(64, 16), radii=((0.1, 0.2), (0.3, 0.6)), nsamples=((8, 16), (8, 16)),
                                             sa_mlps=(((16, 32), (16, 32)), ((32, 64), (32, 64))),
                                             fp_mlps=((32, 32), (64, 64))))
CONFIG = TrainConfig(steps=4, batch_size=2, num_contacts=32, num_ap=60, num_reg=32, checkpoint_every=2, val_every=2,
                     val_objects=1, val_views=1, threads=1)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Two soda cans and two cuboids: two train objects, two test objects."""
    objects = tmp_path_factory.mktemp("objects")
    generate_objects(objects, 2, seed=0, categories=("soda_can", "cuboid"))
    out = tmp_path_factory.mktemp("data")
    generate_dataset(objects, out, GenerateConfig(grasps_per_object=60, views=2, seed=3), workers=1, progress=False)
    return out


def _tiny_count(state_dict) -> int:
    return sum(int(((v.abs() < TINY) & (v != 0)).sum()) for v in state_dict.values() if v.is_floating_point())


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
