"""The contact head: config rules, the planner keeping the best contacts by it, the teacher's
contact scores it learns, and its fit."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from test_gpnet_model import SMALL, _box_object

from gpnet_ros.model.checkpoint import load_model, save_checkpoint
from gpnet_ros.model.gpnet import GPNet, GPNetConfig
from gpnet_ros.planning.gpnet_planner import GPNetPlanner
from gpnet_ros.training.contact_head import ContactHeadConfig, HeadData, fit, input_cloud, kept_share

HEADED = replace(SMALL, contacts=16, contact_head=8, contact_keep=6)


def _cloud() -> np.ndarray:
    return input_cloud(_box_object().views[0], SMALL.num_points, np.random.default_rng(0))


def test_config_refuses_keeping_contacts_without_a_head_and_old_files_have_none():
    with pytest.raises(ValueError, match="contact head"):
        GPNetConfig(contact_keep=4)
    with pytest.raises(ValueError, match=">= 0"):
        GPNetConfig(contact_head=-1)
    old = GPNetConfig().to_dict()
    del old["contact_head"], old["contact_keep"]
    assert GPNetConfig.from_dict(old).contact_head == 0 and GPNet(GPNetConfig.from_dict(old)).contact_head is None
    with pytest.raises(ValueError, match="no contact head"):
        GPNet(SMALL).contact_logits(torch.zeros(3, 32))
    with pytest.raises(ValueError, match="contact_keep"):
        GPNetPlanner(GPNet(SMALL), contact_keep=-1)


def test_the_planner_proposes_at_the_contacts_the_head_ranks_best(tmp_path):
    torch.manual_seed(0)
    model = GPNet(HEADED).eval()
    pts = _cloud()
    planner = GPNetPlanner(model, checks="none", min_keep=0, ap_threshold=0.0, score_threshold=0.0, width_bias=0.0)
    grasps = planner.plan(pts, np.random.default_rng(5))
    assert grasps.stats["contacts"] == 6
    # the contacts drawn (the same rng draws), and the 6 the head ranks first among them
    drawn = planner._inputs(pts, np.random.default_rng(5))
    feats = model.encode(torch.as_tensor(drawn.pts, dtype=torch.float32)[None])[0]
    with torch.no_grad():
        best = model.contact_logits(feats[torch.as_tensor(drawn.contact_idx)]).topk(6).indices.numpy()
    allowed = drawn.pts[drawn.contact_idx[best]]
    # every grasp has one jaw contact on a kept contact point (c1 = p_i; width_bias 0)
    c1 = grasps.centres - 0.5 * grasps.widths[:, None] * grasps.rotations[:, :, 0]
    c2 = grasps.centres + 0.5 * grasps.widths[:, None] * grasps.rotations[:, :, 0]
    near = np.minimum(np.linalg.norm(c1[:, None] - allowed[None], axis=2).min(1),
                      np.linalg.norm(c2[:, None] - allowed[None], axis=2).min(1))
    assert len(grasps) > 0 and near.max() < 1e-5
    # keeping every contact is the model without the head, grasp for grasp
    every = replace(planner, contact_keep=0).plan(pts, np.random.default_rng(5))
    state = {k: v for k, v in model.state_dict().items() if not k.startswith("contact_head.")}
    plain = GPNet(replace(HEADED, contact_head=0, contact_keep=0)).eval()
    plain.load_state_dict(state)
    same = replace(planner, model=plain).plan(pts, np.random.default_rng(5))
    assert every.stats["contacts"] == 16 and np.array_equal(every.centres, same.centres)
    assert np.array_equal(every.scores, same.scores) and len(every) > len(grasps)
    # the head and its setting travel in the checkpoint
    save_checkpoint(tmp_path / "h.pt", model, {})
    loaded, _ = load_model(tmp_path / "h.pt")
    assert loaded.config.contact_keep == 6
    again = replace(planner, model=loaded).plan(pts, np.random.default_rng(5))
    assert np.array_equal(again.centres, grasps.centres)


def test_contact_scores_are_the_best_product_score_of_each_contacts_grasps():
    """What the head learns: per contact, the best score x antipodal probability of the grasps
    the planner regresses there (checks off, every proposal above the antipodal threshold)."""
    torch.manual_seed(0)
    model = GPNet(replace(SMALL, contacts=16)).eval()
    pts = _cloud()
    planner = GPNetPlanner(model, checks="none", min_keep=0, score_threshold=0.0, ap_threshold=0.45)
    drawn = planner._inputs(pts, np.random.default_rng(2))
    feats = model.encode(torch.as_tensor(drawn.pts, dtype=torch.float32)[None])[0]
    scores = planner.contact_scores(drawn.pts, feats, drawn.contact_idx)
    grasps = planner.plan(pts, np.random.default_rng(2))
    assert scores.shape == (16,) and len(grasps) > 0 and (scores > 0).sum() >= 2
    assert float(scores.max()) == pytest.approx(float(grasps.scores.max()), rel=1e-6)
    # one contact alone: its score is the best of its own grasps
    c = int(scores.argmin() if scores.min() > 0 else scores.argmax())
    one = planner.contact_scores(drawn.pts, feats, drawn.contact_idx[[c]])
    assert float(one[0]) == pytest.approx(float(scores[c]), rel=1e-6)


def test_kept_share_on_a_hand_made_case():
    targets = torch.tensor([0.9, 0.1, 0.5, 0.0, 0.2, 0.8])
    cloud = torch.tensor([0, 0, 0, 1, 1, 1])
    logits = torch.tensor([0.0, 1.0, 2.0, 3.0, 2.0, 1.0])    # keeps 2 and 1 / 3 and 4
    m = kept_share(logits, targets, cloud, keep=2)
    assert m["clouds"] == 2 and m["best_kept"] == 0.0
    assert m["kept_best"] == pytest.approx((0.5 / 0.9 + 0.2 / 0.8) / 2)
    assert kept_share(targets, targets, cloud, keep=1) == {"kept_best": 1.0, "best_kept": 1.0, "clouds": 2}


def test_fit_learns_a_score_planted_in_the_features():
    """A head fitted to targets that depend on one feature ranks rows by it (seeded)."""
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4000, 16, generator=g)
    targets = torch.sigmoid(3.0 * x[:, 3])
    data = HeadData(x, targets, torch.arange(4000) // 40)
    head, losses = fit(16, data, ContactHeadConfig(hidden=16, epochs=15, batch=256), progress=False)
    assert losses[-1] < losses[0] - 0.05
    with torch.no_grad():
        logits = head(x).squeeze(1)
    m = kept_share(logits, targets, data.cloud, keep=5)
    rand = kept_share(torch.rand(4000, generator=g), targets, data.cloud, keep=5)
    assert m["best_kept"] > 0.9 > rand["best_kept"] + 0.4


def test_when_no_grasp_of_the_kept_contacts_passes_the_checks_every_contact_is_tried():
    """The fallback: where the kept contacts' grasps all fail the checks the planner gives what
    the model gives without the head (the same grasps); elsewhere the kept contacts' own."""
    torch.manual_seed(0)
    model = GPNet(replace(HEADED, contact_keep=1)).eval()
    plain = GPNet(replace(HEADED, contact_head=0, contact_keep=0)).eval()
    plain.load_state_dict({k: v for k, v in model.state_dict().items() if not k.startswith("contact_head.")})
    pts = _cloud()
    planner = GPNetPlanner(model, checks="table", min_keep=0, ap_threshold=0.0, score_threshold=0.0)
    fell_back, kept_own = 0, 0
    for seed in range(12):
        got = planner.plan(pts, np.random.default_rng(seed))
        want = replace(planner, model=plain).plan(pts, np.random.default_rng(seed))
        if got.stats.get("contacts_fallback"):
            fell_back += 1
            assert got.stats["contacts"] == 16 and np.array_equal(got.centres, want.centres)
            assert np.array_equal(got.scores, want.scores)
        else:
            kept_own += 1
            assert got.stats["contacts"] == 1 and 0 < len(got) < len(want)
    assert fell_back and kept_own
