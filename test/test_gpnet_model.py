"""GPNet: forward/backward, over-fitting one object, checkpoints, the planner path."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from gpnet_ros.model.checkpoint import FORMAT, VERSION, CheckpointError, load_model, save_checkpoint
from gpnet_ros.model.gpnet import GPNet, GPNetConfig
from gpnet_ros.model.pointnet2 import PointNet2Config
from gpnet_ros.model.proposals import GroundTruth, ProposalConfig, anchor_grid, proposal_pairs, proposal_targets
from gpnet_ros.model.training_data import ObjectData, make_sample
from gpnet_ros.training.train import training_step
from gpnet_ros.training.train_config import TrainConfig

SMALL = GPNetConfig(num_points=256, neighbours=16, neighbour_stride=1, direction_bins=0, local_dim=32, head_hidden=32,
                    backbone=PointNet2Config(npoints=(64, 16), radii=((0.1, 0.2), (0.3, 0.6)),
                                             nsamples=((8, 16), (8, 16)),
                                             sa_mlps=(((16, 32), (16, 32)), ((32, 64), (32, 64))),
                                             fp_mlps=((32, 32), (64, 64))))


def _box_object(seed=0) -> ObjectData:
    """A 5 x 6 x 10 cm box: a partial cloud of three faces and antipodal grasps across it."""
    rng = np.random.default_rng(seed)
    n = 1500
    f = rng.integers(0, 3, n)
    u, v = rng.uniform(-1, 1, n), rng.uniform(0, 1, n)
    pts = np.where(f[:, None] == 0, np.c_[u * 0.025, v * 0.06 - 0.03, np.full(n, 0.1)],
                   np.where(f[:, None] == 1, np.c_[np.full(n, 0.025), u * 0.03, v * 0.1],
                            np.c_[u * 0.025, np.full(n, 0.03), v * 0.1]))
    k = 300
    z = rng.uniform(0.02, 0.09, k)
    y = rng.uniform(-0.025, 0.025, k)
    c1, c2 = np.c_[np.full(k, -0.025), y, z], np.c_[np.full(k, 0.025), y, z]
    pitch = rng.uniform(-np.pi / 2, np.pi / 2, k)
    positive = np.abs(pitch) < 1.0
    return ObjectData("box", "cuboid", c1, c2, (c1 + c2) / 2, pitch, positive, [pts])


def test_targets_on_a_hand_made_case():
    cfg = ProposalConfig()
    gt = GroundTruth.from_arrays(np.array([[0.0, 0, 0.05]]), np.array([[0.04, 0, 0.05]]), np.array([[0.02, 0, 0.05]]),
                                 np.array([0.3]), np.array([True]))
    contacts = np.array([[0.0, 0, 0.05], [0.04, 0, 0.05], [0.0, 0.05, 0.05]])
    anchors = np.array([[0.02, 0, 0.05], [0.02, 0.0, 0.12]])
    pc, pa = proposal_pairs(contacts, anchors, cfg.pair_max_distance)
    matches = [np.array([0]), np.array([1]), np.array([], dtype=int)]  # contact-first rows of gt
    t = proposal_targets(contacts, anchors, pc, pa, matches, gt, cfg)
    by = {(int(c), int(a)): i for i, (c, a) in enumerate(zip(pc, pa, strict=True))}
    assert t.ap_label[by[(0, 0)]] == 1 and t.reg_mask[by[(0, 0)]]
    np.testing.assert_allclose(t.offset[by[(0, 0)]], 0.0, atol=1e-7)
    assert t.pitch[by[(0, 0)], 0] == pytest.approx(0.3)
    assert t.pitch[by[(1, 0)], 0] == pytest.approx(-0.3)  # the other contact sees -phi
    assert t.ap_label[by[(0, 1)]] == 0                    # anchor 7 cm above: too far from the centre
    assert (2, 0) not in by or t.ap_label[by[(2, 0)]] == 0
    assert len(anchor_grid(cfg)) == 1000


def test_forward_backward_on_a_tiny_batch():
    torch.manual_seed(0)
    model = GPNet(SMALL)
    rng = np.random.default_rng(0)
    batch = [make_sample(_box_object(i), 0, SMALL.num_points, 32, SMALL.proposals, rng) for i in range(2)]
    losses = training_step(model, batch, TrainConfig(), torch.device("cpu"))
    losses["total"].backward()
    assert torch.isfinite(losses["total"])
    missing = [n for n, p in model.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
    assert not missing, missing


def test_loss_decreases_when_overfitting_one_object():
    torch.manual_seed(0)
    model = GPNet(SMALL)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    sample = make_sample(_box_object(), 0, SMALL.num_points, 48, SMALL.proposals, np.random.default_rng(1),
                         augment=False)
    first = last = None
    for _ in range(40):
        losses = training_step(model, [sample], TrainConfig(), torch.device("cpu"))
        opt.zero_grad()
        losses["total"].backward()
        opt.step()
        value = float(losses["total"].detach())
        first = first if first is not None else value
        last = value
    assert last < 0.6 * first, (first, last)


def test_checkpoint_round_trip_gives_identical_outputs(tmp_path):
    torch.manual_seed(0)
    model = GPNet(replace(SMALL, naive=True)).eval()
    path = save_checkpoint(tmp_path / "m.pt", model, {"dataset": {"manifest_id": "abc"}, "metrics": {"x": 1.0}})
    loaded, payload = load_model(path)
    assert loaded.config == model.config and payload["dataset"]["manifest_id"] == "abc"
    xyz = torch.rand(1, SMALL.num_points, 3) * 0.05
    with torch.no_grad():
        torch.testing.assert_close(loaded.encode(xyz), model.encode(xyz), rtol=0, atol=0)

    from gpnet_ros.planning.gpnet_planner import GPNetPlanner

    pts = _box_object().views[0]
    a = GPNetPlanner(model, min_keep=5, checks="none").plan(pts, np.random.default_rng(3))
    b = GPNetPlanner(loaded, min_keep=5, checks="none").plan(pts, np.random.default_rng(3))
    assert len(a) >= 1 and np.array_equal(a.centres, b.centres) and np.all(a.widths <= 0.085)


def test_bad_checkpoints_give_clear_errors(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_model(tmp_path / "missing.pt")
    model = GPNet(SMALL)
    path = save_checkpoint(tmp_path / "m.pt", model)
    data = path.read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_model(tmp_path / "cut.pt")
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a gpnet_ros GPNet checkpoint"):
        load_model(tmp_path / "other.pt")
    payload = torch.load(path, weights_only=True)
    payload["config"]["local_dim"] = 48
    torch.save(payload, tmp_path / "mismatch.pt")
    with pytest.raises(CheckpointError, match="does not match"):
        load_model(tmp_path / "mismatch.pt")


class _WritesAFile:
    """Unpickling this runs code: it writes the file named at pickling time."""

    def __init__(self, target: str) -> None:
        self.target = target

    def __reduce__(self):
        return (Path.write_text, (Path(self.target), "code ran while unpickling"))


def test_a_checkpoint_that_would_run_code_is_refused_unexecuted(tmp_path):
    """grasp_server's model_path can be set over DDS: a file whose unpickling runs code (here: it
    writes a file) must be refused with the reason, and the code must not run."""
    target = tmp_path / "pwned.txt"
    payload = {"format": FORMAT, "version": VERSION, "config": SMALL.to_dict(),
               "state_dict": GPNet(SMALL).state_dict(), "hook": _WritesAFile(str(target))}
    torch.save(payload, tmp_path / "crafted.pt")
    with pytest.raises(CheckpointError, match="holds objects other than tensors"):
        load_model(tmp_path / "crafted.pt")
    assert not target.exists()
    # the shipped models and a freshly saved one load as before
    load_model(save_checkpoint(tmp_path / "plain.pt", GPNet(SMALL)))


def test_pooled_shortcut_equals_the_plain_masked_max():
    torch.manual_seed(0)
    model = GPNet(SMALL).eval()
    pts = torch.as_tensor(_box_object().views[0][:SMALL.num_points], dtype=torch.float32)
    with torch.no_grad():
        feats = model.encode(pts[None])[0]
        ctx = model.local_context(pts, feats, torch.arange(0, 200, 5))
        pc = torch.randint(0, len(ctx.contact_xyz), (500,))
        towards = ctx.contact_xyz[pc] + torch.randn(500, 3) * 0.04
        got = model.pooled(ctx, pc, towards)
        v = ctx.contact_xyz[pc] - towards
        v = v / v.norm(dim=1, keepdim=True)
        cos = (ctx.rel[pc] * v[:, None]).sum(2) / ctx.dist[pc].clamp_min(1e-9)
        keep = ctx.dist[pc] * (cos.abs() + 1) <= model.config.neighbourhood_eps
        keep[:, 0] = True
        want = ctx.hidden[pc].masked_fill(~keep[..., None], float("-inf")).max(1).values
    assert (~keep.all(1)).any() and keep.all(1).any()  # both paths are exercised
    torch.testing.assert_close(got, want, rtol=0, atol=0)


BINNED = replace(SMALL, neighbours=24, neighbour_stride=2, direction_bins=12)


def test_binned_pool_equals_exact_eq7_along_each_bin_direction():
    """A proposal whose direction is exactly a bin's direction gets the exact eq. (7) pool."""
    torch.manual_seed(0)
    model = GPNet(BINNED).eval()
    exact = GPNet(replace(BINNED, direction_bins=0)).eval()
    exact.load_state_dict(model.state_dict())
    pts = torch.as_tensor(_box_object().views[0][:BINNED.num_points], dtype=torch.float32)
    with torch.no_grad():
        feats = model.encode(pts[None])[0]
        ctx = model.local_context(pts, feats, torch.arange(0, 200, 5))
        ctx_exact = exact.local_context(pts, feats, torch.arange(0, 200, 5))
        pc = torch.arange(len(ctx.contact_xyz)).repeat_interleave(BINNED.direction_bins)
        bins = torch.arange(BINNED.direction_bins).repeat(len(ctx.contact_xyz))
        sign = torch.where(torch.rand(len(pc)) < 0.5, -1.0, 1.0)[:, None]
        towards = ctx.contact_xyz[pc] - sign * 0.03 * model.directions[bins]
        assert torch.equal(model.direction_bin(ctx, pc, towards), bins)
        want = exact.pooled(ctx_exact, pc, towards)
        got = ctx.binned[pc, bins]
    assert ctx.knn.shape[1] == 24 and ctx.dist[:, -1].min() > 0  # strided: every 2nd of the 48 nearest
    torch.testing.assert_close(got, want, rtol=0, atol=0)
    assert not torch.equal(ctx.binned[:, 0], ctx.binned[:, 5])   # the pool depends on the direction


def test_binned_pool_values_and_gradients_equal_the_plain_masked_max():
    """The gathered arg-max gives the plain masked max's values and, through the ReLU that
    produces the neighbour features, its gradients; inference's zero-masked max the same values."""
    torch.manual_seed(0)
    model = GPNet(BINNED)
    rel = torch.randn(40, 24, 3) * 0.02
    rel[:, 0] = 0.0
    dist = rel.norm(dim=2)
    x = torch.randn(40, 24, BINNED.local_dim, requires_grad=True)
    keep = (rel @ model.directions.T).abs() + dist[..., None] <= BINNED.neighbourhood_eps
    keep[:, 0, :] = True
    assert 0 < keep.float().mean() < 1
    plain = torch.where(keep.transpose(1, 2)[..., None], x.relu()[:, None], torch.tensor(float("-inf"))).amax(dim=2)
    got = model._binned_pools(rel, dist, x.relu(), chunk=16)
    w = torch.randn_like(plain)
    want_grad, = torch.autograd.grad((plain * w).sum(), x)
    got_grad, = torch.autograd.grad((got * w).sum(), x)
    assert torch.equal(got, plain) and torch.equal(got_grad, want_grad) and got_grad.abs().sum() > 0
    with torch.no_grad():   # inference zeroes the dropped neighbours instead (the features are >= 0)
        for chunk in (1, 7, 64):
            assert torch.equal(model._binned_pools(rel, dist, x.relu(), chunk=chunk), plain)


def test_binned_heads_equal_the_unsplit_first_layer():
    """The split first layer (per contact/bin + per proposal) is the same linear map."""
    torch.manual_seed(1)
    model = GPNet(BINNED).eval()
    pts = torch.as_tensor(_box_object().views[0][:BINNED.num_points], dtype=torch.float32)
    with torch.no_grad():
        ctx = model.local_context(pts, model.encode(pts[None])[0], torch.arange(0, 100, 3))
        pc = torch.randint(0, len(ctx.contact_xyz), (300,))
        anchors = ctx.contact_xyz[pc] + torch.randn(300, 3) * 0.03
        ap, _, _ = model.propose(ctx, pc, anchors)
        x = torch.cat([ctx.binned[pc, model.direction_bin(ctx, pc, anchors)],
                       model._anchor_features(ctx.contact_xyz[pc], anchors)], 1)
        want = model.ap_head(x).squeeze(1)
    torch.testing.assert_close(ap, want, rtol=1e-5, atol=1e-5)


def test_a_checkpoint_config_without_the_newer_fields_keeps_its_behaviour():
    """Checkpoints written before neighbour_stride / direction_bins existed were trained with every
    nearest point and exact eq. (7); they must not load with today's defaults (12 bins, stride 5)."""
    old = GPNetConfig().to_dict()
    del old["neighbour_stride"], old["direction_bins"], old["contacts"], old["contact_sampling"]
    config = GPNetConfig.from_dict(old)
    assert (config.neighbour_stride, config.direction_bins, config.contacts) == (1, 0, 256)
    assert config.contact_sampling == "random"
    assert GPNetConfig.from_dict(GPNetConfig().to_dict()) == GPNetConfig()
    with pytest.raises(ValueError, match="contact_sampling"):
        GPNetConfig.from_dict({**GPNetConfig().to_dict(), "contact_sampling": "grid"})


def test_farthest_point_contacts_spread_over_the_cloud():
    """contact_sampling "fps": distinct contacts, drawn from the planner's rng (same seed, same
    contacts), farther apart than uniform draws (the nearest pair), and the model's setting is
    the planner's default."""
    from gpnet_ros.planning.gpnet_planner import GPNetPlanner, _contacts

    pts = _box_object().views[0][:512]

    def nearest_pair(idx):
        d = np.linalg.norm(pts[idx, None] - pts[None, idx], axis=2)
        return d[~np.eye(len(idx), dtype=bool)].min()

    fps = _contacts(pts, 32, "fps", np.random.default_rng(0))
    assert len(np.unique(fps)) == 32 and np.array_equal(fps, _contacts(pts, 32, "fps", np.random.default_rng(0)))
    assert not np.array_equal(fps, _contacts(pts, 32, "fps", np.random.default_rng(1)))
    uniform = [nearest_pair(_contacts(pts, 32, "random", np.random.default_rng(s))) for s in range(5)]
    assert nearest_pair(fps) > 2 * max(uniform)
    torch.manual_seed(0)
    model = GPNet(replace(SMALL, contacts=8, contact_sampling="fps")).eval()

    def contacts_of(planner):   # the contacts a plan of this cloud would use
        return planner._inputs(pts, np.random.default_rng(3)).contact_idx

    a = contacts_of(GPNetPlanner(model))
    b = contacts_of(GPNetPlanner(model, contact_sampling="random"))
    c = contacts_of(GPNetPlanner(model, contact_sampling="fps"))
    assert len(a) == 8 and np.array_equal(a, c) and not np.array_equal(np.sort(a), np.sort(b))
    with pytest.raises(ValueError, match="contact_sampling"):
        GPNetPlanner(model, contact_sampling="grid")


def test_binned_model_trains_and_round_trips(tmp_path):
    torch.manual_seed(0)
    model = GPNet(BINNED)
    s = make_sample(_box_object(), 0, BINNED.num_points, 32, BINNED.proposals, np.random.default_rng(0))
    losses = training_step(model, [s], TrainConfig(num_contacts=32), torch.device("cpu"))
    losses["total"].backward()
    assert all(p.grad is not None for p in model.local_mlp.parameters())
    save_checkpoint(tmp_path / "b.pt", model, {})
    loaded, _ = load_model(tmp_path / "b.pt")
    assert loaded.config == BINNED
    want, got = model.state_dict(), loaded.state_dict()
    assert want.keys() == got.keys() and all(torch.equal(want[k], got[k]) for k in want)


def test_planner_ranking_and_gripper_checks():
    from gpnet_ros.gripper.checks import GripperChecks
    from gpnet_ros.planning.gpnet_planner import GPNetPlanner

    torch.manual_seed(3)
    model = GPNet(SMALL).eval()
    pts = _box_object().views[0]

    def plan(**kw):
        return GPNetPlanner(model, min_keep=200, **kw).plan(pts, np.random.default_rng(3))

    by_score, by_product = plan(rank="score", checks="none"), plan(rank="product", checks="none")
    # the same grasps; the product multiplies in the antipodal probability (< 1)
    assert len(by_score) > 50 and np.array_equal(by_score.centres, by_product.centres)
    assert np.all(by_product.scores < by_score.scores) and np.all(by_product.scores > 0)
    checker = GripperChecks()   # the antipodal baseline's gripper model, full stroke
    on_table = plan(rank="product", checks="table")
    clear = checker.clear_of_table(by_product)
    assert 0 < clear.sum() < len(by_product)        # this cloud reaches the table: some go
    table_free = checker.table_free(by_product)     # ... and some of those clear it deeper
    assert clear.sum() <= len(table_free) < len(by_product)
    assert np.array_equal(on_table.centres, table_free.centres)
    # the cloud checks keep exactly the grasps the baseline's gripper model passes, in order,
    # at the depth it chose (with the shipped model: an untrained one's grasps all fail them)
    shipped = GPNetPlanner.from_checkpoint(min_keep=200)
    by_product = replace(shipped, checks="none").plan(pts, np.random.default_rng(3))
    on_cloud = shipped.plan(pts, np.random.default_rng(3))
    free = checker.collision_free(pts, by_product).sorted()
    assert 0 < len(free) < len(by_product)
    # checked best first in blocks until enough passed and no unchecked one can outrank them:
    # the best enough_checked are exactly those of checking everything
    n = min(len(on_cloud), shipped.enough_checked)
    assert len(on_cloud) >= min(len(free), shipped.enough_checked)
    assert np.array_equal(on_cloud.centres[:n], free.centres[:n])
    assert np.array_equal(on_cloud.scores[:n], free.scores[:n])
    everything = replace(shipped, enough_checked=10**9).plan(pts, np.random.default_rng(3))
    assert np.array_equal(everything.centres, free.centres)
    with pytest.raises(ValueError, match="checks"):
        GPNetPlanner(model, checks="physics")
    with pytest.raises(ValueError, match="rank"):
        GPNetPlanner(model, rank="best")


@pytest.mark.slow
def test_predict_bench_measures_each_check_setting_in_one_run(capsys):
    from gpnet_ros.bench.predict_bench import print_predict_bench, run_predict_bench

    r = run_predict_bench(sizes=(1024,), repeats=1, threads=1, checks=("none", "cloud"))
    none, cloud = r["sizes"][1024]["none"], r["sizes"][1024]["cloud"]
    assert none["runs"] == cloud["runs"] == 6
    assert none["stages_s"]["checks"] < 0.2 * cloud["stages_s"]["checks"]
    assert none["proposals_evaluated"] == cloud["proposals_evaluated"] > 1000
    print_predict_bench(r)
    assert "checks=cloud" in capsys.readouterr().out


def test_loading_zeroes_tiny_weights_without_changing_the_grasps(tmp_path):
    """Adam's coupled decay leaves weights of 1e-38..1e-35 on dead units (the v1 models had 673k;
    they slow CPU products ~20x). load_model zeroes them and the planner's grasps stay the same.
    The shipped v2 model was trained with them zeroed, so a copy gets 5000 of them here."""
    from gpnet_ros.model.checkpoint import read_checkpoint, write_payload
    from gpnet_ros.model.tiny_weights import TINY, zero_tiny_weights
    from gpnet_ros.planning.gpnet_planner import GPNetPlanner, default_model_path

    payload = read_checkpoint(default_model_path())
    rng = np.random.default_rng(0)
    for name in [k for k, v in payload["state_dict"].items() if v.dtype == torch.float32 and v.numel() > 5000][:5]:
        flat = payload["state_dict"][name].view(-1)
        idx = torch.as_tensor(rng.choice(flat.numel(), 1000, replace=False))
        flat[idx] = torch.as_tensor(rng.uniform(1e-38, 1e-35, 1000), dtype=torch.float32)
    path = write_payload(tmp_path / "tiny.pt", payload)
    raw = GPNet(GPNetConfig.from_dict(payload["config"]))
    raw.load_state_dict(payload["state_dict"])
    raw.eval()
    loaded, _ = load_model(path)

    def tiny(m):
        return sum(int(((p.abs() < TINY) & (p != 0)).sum()) for p in m.parameters())

    assert tiny(raw) >= 5000 and tiny(loaded) == 0
    for a, b in zip(raw.parameters(), loaded.parameters(), strict=True):   # nothing else moved
        big = a.abs() >= TINY
        assert torch.equal(a[big], b[big]) and torch.all(b[~big] == 0)
    pts = _box_object().views[0]
    plans = [GPNetPlanner(m, checks="none").plan(pts, np.random.default_rng(3)) for m in (raw, loaded)]
    assert len(plans[0]) > 100 and len(plans[0]) == len(plans[1])
    np.testing.assert_allclose(plans[0].centres, plans[1].centres, rtol=0, atol=1e-7)
    np.testing.assert_allclose(plans[0].scores, plans[1].scores, rtol=0, atol=1e-7)
    n = tiny(raw)
    assert zero_tiny_weights(loaded) == 0 and zero_tiny_weights(raw) == n and tiny(raw) == 0


def test_stage_timings_travel_with_the_grasps_they_describe():
    from gpnet_ros.planning.gpnet_planner import GPNetPlanner
    from gpnet_ros.planning.registry import PlanRequest, plan_grasps

    planner = GPNetPlanner.from_checkpoint(min_keep=5)   # the shipped model: every stage runs
    grasps = planner.plan(_box_object().views[0], np.random.default_rng(0))
    assert len(grasps) > 2 and grasps.stats["proposals_evaluated"] > 0 and grasps.stats["backbone"] > 0
    assert {"proposals", "classification", "checks"} <= set(grasps.stats)
    assert grasps.subset(slice(0, 2)).stats == {}   # a subset is no longer the planner's output
    empty = planner.plan(np.zeros((5, 3)), np.random.default_rng(0))   # too few points: no stage ran
    assert len(empty) == 0 and empty.stats == {"proposals_evaluated": 0}
    result = plan_grasps(planner, PlanRequest(points=_box_object().views[0], frame="object"))
    assert result.planner_stats["backbone"] > 0 and set(result.timings_s) == {"prepare", "planner", "nms"}


@pytest.mark.slow
def test_checks_skip_only_grasps_that_cannot_change_what_is_kept():
    """plan_grasps hands GPNet its selection (NMS, max_grasps, obstacles): the cloud checks skip
    the grasps NMS would drop behind a final one and stop once max_grasps are final, and the
    caller gets exactly what checking every grasp gives, with and without obstacles."""
    from gpnet_ros.planning.gpnet_planner import GPNetPlanner
    from gpnet_ros.planning.registry import PlanRequest, plan_grasps

    shipped = GPNetPlanner.from_checkpoint(min_keep=200)
    everything = replace(shipped, enough_checked=10**9)

    class CheckEverything:  # the same planner without the selection keyword
        name = "everything"

        def plan(self, points, rng, viewpoint=None):
            return everything.plan(points, rng, viewpoint)

    pts = _box_object().views[0]
    obstacles = pts[pts[:, 0] > pts[:, 0].mean()] + np.array([0.0, 0.06, 0.0])
    skipped = 0
    for max_grasps in (3, 20):
        for obs in (None, obstacles):
            request = PlanRequest(points=pts, frame="object", max_grasps=max_grasps, obstacles=obs, seed=1)
            got, want = plan_grasps(shipped, request), plan_grasps(CheckEverything(), request)
            assert got.status == want.status and len(got.grasps) == len(want.grasps) > 0
            assert np.array_equal(got.grasps.centres, want.grasps.centres)
            assert np.array_equal(got.grasps.scores, want.grasps.scores)
            skipped += want.planner_stats["checked"] - got.planner_stats["checked"]
    assert skipped > 0


@pytest.mark.slow
def test_planner_bench_runs_named_checkpoints_beside_the_planners(capsys):
    """gpnet bench planners --model NAME=PATH: the checkpoint's planner takes its turns with the
    others, and its stage medians (the network's share among them) are printed."""
    from pathlib import Path

    from gpnet_ros.bench.planner_bench import print_planner_bench, run_planner_bench

    v2 = Path(__file__).resolve().parents[1] / "models" / "gpnet.pt"  # GPNet v2
    r = run_planner_bench(["antipodal"], sizes=(1024,), repeats=1, models={"gpnet_v2": str(v2)})
    assert set(r) == {"antipodal", "gpnet_v2"} and r["gpnet_v2"][1024]["runs"] == 6
    stages = r["gpnet_v2"][1024]["stages_s"]
    assert set(stages) == {"backbone", "proposals", "classification", "checks", "network"}
    assert stages["network"] >= stages["backbone"] > 0 and r["antipodal"][1024]["stages_s"] == {}
    print_planner_bench(r)
    out = capsys.readouterr().out
    assert "gpnet_v2 / antipodal: 1024 pts" in out and "network" in out
    assert "gpnet_v2 / antipodal, request by request (median [quartiles]): 1024 pts" in out


def test_planner_bench_says_how_often_a_contact_head_fell_back(capsys):
    from gpnet_ros.bench.planner_bench import print_planner_bench

    print_planner_bench({"antipodal": {1024: {"median_s": 0.03, "runs": 6}},
                         "gpnet": {1024: {"median_s": 0.04, "runs": 6, "fallbacks": 2}},
                         "other": {1024: {"median_s": 0.05, "runs": 6, "fallbacks": 0}}})
    out = capsys.readouterr().out
    assert "gpnet        1024 pts: planned from every contact on 2 of 6 clouds" in out
    assert "other        1024 pts: planned" not in out


def test_paired_ratios_pair_the_runs_of_one_request():
    from gpnet_ros.bench.planner_bench import paired_ratios

    # the machine twice as fast for the second half of the run: every request's ratio is still 2
    base = [1.0, 1.0, 1.0, 0.5, 0.5, 0.5]
    times = [2 * b for b in base]
    assert paired_ratios(times, base) == (2.0, 2.0, 2.0)
    slow = [4.0, 4.0, 4.0, 1.0, 1.0, 1.0]
    mid, lo, hi = paired_ratios(slow, base)
    assert lo == pytest.approx(2.0) and hi == pytest.approx(4.0) and mid == pytest.approx(3.0)
    with pytest.raises(ValueError, match="same requests"):
        paired_ratios([1.0], base)
