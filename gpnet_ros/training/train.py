"""GPNet training: ``gpnet train --data DIR --config config/gpnet.yaml --out runs/NAME``.

Seeded and resumable (``--resume`` continues from ``<out>/last.pt`` with the same sample
stream), progress bar with the losses, periodic checkpoints, validation on the val split (of
every shard given) with the rule-based metric, loss and metric curves as PNG. CPU by default, CUDA with
``--device cuda``; several GPUs/processes with ``torchrun --nproc_per_node N -m
gpnet_ros.cli.main train ...`` (DistributedDataParallel; rank 0 alone validates and writes).

Interruption: checkpoints are written atomically, and ``history.jsonl`` keeps exactly the rows
the resumed checkpoint covers (later ones, written before a kill, are dropped on resume), so a
run killed at any moment and resumed has each step's row once, the same rows as an
uninterrupted run. ``batch_size`` is the GLOBAL batch: cloud ``i`` of step ``s`` is a function
of (seed, s, i) only and DDP rank ``r`` of ``W`` takes clouds ``r*B/W .. (r+1)*B/W - 1``, so the
run sees the same clouds for any number of processes (logged losses are their global means).

Deviation from the paper, on purpose: Adam (lr 1e-3, cosine decay, weight decay 1e-4) instead
of SGD lr 1e-3 / momentum 0.9 — a CPU budget of a few thousand steps needs the faster optimiser
(the official code also uses Adam, at 1e-4).
"""
from __future__ import annotations

import fcntl
import json
import logging
import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from gpnet_ros.core.atomic_io import atomic_write_text
from gpnet_ros.core.figures import pyplot, save_figure
from gpnet_ros.core.progress import Progress
from gpnet_ros.data.labels import is_label_set, label_set_folder
from gpnet_ros.model.checkpoint import read_checkpoint, save_checkpoint
from gpnet_ros.model.gpnet import GPNet, GPNetConfig, _tuplify
from gpnet_ros.model.losses import antipodal_loss, classification_loss, regression_loss
from gpnet_ros.model.tiny_weights import zero_tiny_weights
from gpnet_ros.model.training_data import (
    CloudSample,
    classification_labels,
    load_label_split,
    load_split,
    make_sample,
)
from gpnet_ros.training.online_views import SamplePrefetcher

log = logging.getLogger(__name__)


class TrainingError(RuntimeError):
    """A run cannot start or go on (busy run folder, no usable training cloud); says why."""


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 3000
    batch_size: int = 4            # clouds per step, over all DDP processes together
    lr: float = 1e-3
    weight_decay: float = 1e-4
    alpha: float = 1.0             # weight of L_CLS
    beta: float = 1.0              # weight of L_REG
    num_contacts: int = 128        # contacts sampled per training cloud
    num_ap: int = 600              # antipodal-head proposals per cloud, positives:negatives 3:7
    num_reg: int = 256             # regression / classification proposals per cloud
    augment: bool = True           # random rotation about z
    checkpoint_every: int = 250
    val_every: int = 500
    val_objects: int = 16
    val_views: int = 2
    val_sim: bool = False          # also run the physics trials on the validation views
    select_on: str = "success@10"  # metric that picks best.pt ("sim_success@10" needs val_sim)
    patience: int = 0              # stop after this many validations without a new best (0: never)
    warmup_steps: int = 100        # linear learning-rate warm-up, then a cosine decay to 0 at ``steps``
    grad_clip_norm: float = 10.0   # gradients clipped to this global norm
    seed: int = 0
    threads: int = 2
    render_workers: int = 1        # processes rendering online views beside the step (label sets)
    stored_views: int = 0          # label sets: 0 renders every cloud online; N > 0 renders N fixed views per
                                   # object once (no noise, cached) and trains on those: the stored-views baseline


#: What validate() reports; select_on picks one of them.
VAL_METRICS = ("success@10", "success@100", "coverage@100", "sim_success@10")


def load_config(path: Path | None) -> tuple[GPNetConfig, TrainConfig]:
    """``model:`` and ``train:`` sections of a YAML file (missing keys keep their defaults)."""
    if path is None:
        return GPNetConfig(), TrainConfig()
    import yaml

    raw = yaml.safe_load(Path(path).read_text()) or {}
    model = GPNetConfig.from_dict(_merged(GPNetConfig().to_dict(), raw.get("model") or {}))
    unknown = set(raw.get("train") or {}) - set(TrainConfig.__dataclass_fields__)
    if unknown:
        raise ValueError(f"{path}: unknown train keys {sorted(unknown)}")
    return model, TrainConfig(**(raw.get("train") or {}))


def _merged(defaults: dict, given: dict) -> dict:
    """``defaults`` with ``given``'s keys replaced, nested sections (backbone, proposals) key by
    key: a file that names ``backbone: {npoints: ...}`` keeps the default backbone's widths."""
    out = dict(defaults)
    for key, value in given.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


SAMPLE_STREAM = 2  # version of _samples' draw: a checkpoint of another version does not resume bit-identically


def _samples(objects, step: int, indices: range, config: TrainConfig, model_config: GPNetConfig) -> list[CloudSample]:
    """Clouds ``indices`` of the global batch of step ``step``: cloud ``i`` is a function of
    (seed, step, i) only, whichever process draws it."""
    out = []
    for i in indices:
        rng = np.random.default_rng([config.seed, step, i])
        for _ in range(1000):  # a view with too few points or no proposal gives None: draw again
            obj = objects[rng.integers(len(objects))]
            s = make_sample(obj, int(rng.integers(len(obj.views))), model_config.num_points, config.num_contacts,
                            model_config.proposals, rng, config.augment, config.num_ap, config.num_reg)
            if s is not None:
                out.append(s)
                break
        else:
            raise TrainingError("1000 draws gave no usable training cloud: are the training views empty?")
    return out


def training_step(model: GPNet, batch: list[CloudSample], config: TrainConfig, device: torch.device) -> dict:
    """Losses of one batch (graph attached to ``total``)."""
    core = getattr(model, "module", model)
    xyz = torch.as_tensor(np.stack([s.points for s in batch]), dtype=torch.float32, device=device)
    feats = model(xyz)  # GPNet.forward is the backbone; DDP syncs every parameter's gradient
    l_ap, l_reg, l_cls = [], [], []
    stats = {"ap_acc": [], "cls_pos": []}
    for b, s in enumerate(batch):
        ctx = core.local_context(xyz[b], feats[b], torch.as_tensor(s.contact_idx, device=device))
        rows = np.concatenate([s.ap_sel, s.reg_sel])
        pc = torch.as_tensor(s.pair_contact[rows], device=device)
        anchors = torch.as_tensor(s.anchors[s.pair_anchor[rows]], dtype=torch.float32, device=device)
        ap, offset, pitch = core.propose(ctx, pc, anchors)
        n_ap = len(s.ap_sel)
        ap_label = torch.as_tensor(s.targets.ap_label[s.ap_sel], device=device)
        l_ap.append(antipodal_loss(ap[:n_ap], ap_label))
        stats["ap_acc"].append(float(((ap[:n_ap] > 0).float() == ap_label).float().mean()) if n_ap else float("nan"))
        r = s.reg_sel
        if len(r):
            t = s.targets
            l_reg.append(regression_loss(offset[n_ap:], torch.as_tensor(t.offset[r], device=device), pitch[n_ap:],
                                         torch.as_tensor(t.pitch[r], device=device),
                                         torch.as_tensor(t.pitch_mask[r], device=device)))
            centre = core.centres(anchors[n_ap:], offset[n_ap:])
            phi = torch.atan2(pitch[n_ap:, 1], pitch[n_ap:, 0])
            labels = classification_labels(s, r, centre.detach().cpu().double().numpy(),
                                           phi.detach().cpu().double().numpy())
            logits = core.classify(ctx, pc[n_ap:], centre, pitch[n_ap:])
            l_cls.append(classification_loss(logits, torch.as_tensor(labels, device=device)))
            stats["cls_pos"].append(float(labels.mean()))
    zero = xyz.sum() * 0.0
    L_ap = torch.stack(l_ap).mean()
    L_reg = torch.stack(l_reg).mean() if l_reg else zero
    L_cls = torch.stack(l_cls).mean() if l_cls else zero
    total = L_ap + config.alpha * L_cls + config.beta * L_reg
    return {"total": total, "ap": float(L_ap.detach()), "reg": float(L_reg.detach()), "cls": float(L_cls.detach()),
            "ap_acc": float(np.nanmean(stats["ap_acc"])),
            "cls_pos": float(np.mean(stats["cls_pos"])) if stats["cls_pos"] else 0.0}


def _lr(step: int, config: TrainConfig) -> float:
    warm = min(1.0, (step + 1) / max(config.warmup_steps, 1))
    return config.lr * warm * 0.5 * (1 + math.cos(math.pi * min(step, config.steps) / max(config.steps, 1)))


def validate(model: GPNet, val_objects, config: TrainConfig, device: str) -> dict:
    """Rule-based success/coverage@k% of the current model on the validation objects, and the
    simulated success@10% when ``config.val_sim``."""
    from gpnet_ros.eval.harness import EvalConfig, evaluate
    from gpnet_ros.planning.gpnet_planner import GPNetPlanner

    core = getattr(model, "module", model)
    core.eval()
    try:
        planner = GPNetPlanner(core, device=device, name="gpnet")
        res = evaluate({"gpnet": planner}, val_objects, EvalConfig(views_per_object=config.val_views,
                                                                   sim=config.val_sim, seed=config.seed),
                       progress=False)
    finally:
        core.train()
    o = res["planners"]["gpnet"]["overall"]
    out = {"success@10": o["rule_success"][10], "success@100": o["rule_success"][100],
           "coverage@100": o["rule_coverage"][100]}
    if config.val_sim:
        out["sim_success@10"] = o["sim_success"][10]
    return out


def plot_curves(history: list[dict], png: Path) -> None:
    plt = pyplot()

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4))
    steps = [h["step"] for h in history if "total" in h]
    for key in ("total", "ap", "reg", "cls"):
        vals = [h[key] for h in history if "total" in h]
        if vals:
            k = max(1, len(vals) // 100)
            sm = np.convolve(vals, np.ones(k) / k, mode="valid")
            a.plot(steps[len(steps) - len(sm):], sm, label=key)
    a.set_xlabel("step")
    a.set_title("training losses (smoothed)")
    a.legend()
    a.grid(alpha=0.3)
    val = [h for h in history if "success@10" in h]
    for key in VAL_METRICS:
        rows = [h for h in val if key in h]
        if rows:
            b.plot([h["step"] for h in rows], [h[key] for h in rows], marker="o", label=key)
    b.set_xlabel("step")
    b.set_title("validation (val split)")
    b.set_ylim(0, 1)
    b.grid(alpha=0.3)
    if b.get_legend_handles_labels()[0]:
        b.legend()
    save_figure(fig, png, dpi=100)


def _kept_history(path: Path, start: int) -> list[dict]:
    """Rows of ``path`` that the checkpoint of step ``start`` covers: training rows of steps
    < start and validation rows of steps <= start (validation after ``s`` steps runs before the
    checkpoint of step ``s``). A last line that a kill cut short is dropped."""
    if not path.is_file():
        return []
    rows = []
    lines = path.read_text().splitlines()
    for n, line in enumerate(lines):
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if n != len(lines) - 1:
                raise ValueError(f"{path} line {n + 1} is corrupt; move the file away to resume without it") from None
            log.warning("%s: dropping a last line cut short by an interruption", path)
    return [h for h in rows if h["step"] < start or ("total" not in h and h["step"] == start)]


def _stale_validations(step: int, best: dict, config: TrainConfig) -> int:
    """Validations since the best one, at step ``step``."""
    return (step - best.get("step", 0)) // config.val_every


def _stop_together(stop: bool, world: int, dev: torch.device) -> bool:
    """Rank 0's early-stopping decision, shared with every DDP process (all of them call this at
    each validation step)."""
    if world == 1:
        return stop
    flag = torch.tensor([1 if stop else 0], dtype=torch.int64, device=dev)
    torch.distributed.all_reduce(flag, op=torch.distributed.ReduceOp.MAX)
    return bool(flag.item())


def _global_means(losses: dict, world: int, dev: torch.device) -> dict:
    """The logged scalars of one step averaged over the DDP processes (each saw B/W clouds):
    the losses of the global batch."""
    keys = ("total", "ap", "reg", "cls", "ap_acc", "cls_pos")
    vals = [float(losses["total"].detach())] + [float(losses[k]) for k in keys[1:]]
    if world > 1:
        t = torch.tensor(vals, dtype=torch.float64, device=dev)
        torch.distributed.all_reduce(t)
        vals = (t / world).tolist()
    return dict(zip(keys, vals, strict=True))


def train(data: Path | Sequence[Path], out: Path, model_config: GPNetConfig, config: TrainConfig,
          device: str = "cpu", resume: bool = False, progress: bool = True, init: Path | None = None,
          objects: Path | None = None) -> dict:
    """Train (or resume) into ``out``: last.pt, best.pt, history.jsonl, curves.png. Returns the
    best validation metrics (on DDP rank 0; the others return ``{}``). ``data``: one dataset
    folder or several (shards: their train splits are pooled, validation objects are drawn
    from every shard's val split in turn; the test splits are never read). ``init``: start from that
    checkpoint's weights (same model config) with a fresh optimiser and schedule (fine-tuning);
    a resumable ``out/last.pt`` wins over it. ``data`` may instead be committed label sets
    (labels/<set>, gpnet_ros.data.labels; several are pooled, e.g. the shipped one and the
    user's own): their objects are rebuilt into ``objects/<set>`` (default data/objects) and
    every training cloud is rendered online (training.online_views)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if config.batch_size % world:
        raise ValueError(f"batch_size {config.batch_size} is not a multiple of the {world} processes")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lock = None
    if rank == 0:  # one writer per run folder; the kernel drops the lock when the process dies
        lock = open(out / ".train.lock", "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            raise TrainingError(f"another `gpnet train` is writing to {out}") from None
        for stale in out.glob(".*.tmp"):  # left by a write that a kill interrupted
            stale.unlink()
    if world > 1:
        if device.startswith("cuda"):
            device = f"cuda:{int(os.environ.get('LOCAL_RANK', 0))}"
            torch.cuda.set_device(torch.device(device))
        torch.distributed.init_process_group("nccl" if device.startswith("cuda") else "gloo")
    try:
        return _train(data, out, model_config, config, device, resume, progress, init, rank, world, objects)
    finally:
        if world > 1:
            torch.distributed.destroy_process_group()
        if lock:
            lock.close()


def label_validation_objects(labels: Path, objects: Path, count: int, views: int) -> list:
    """Up to ``count`` objects of a label set's val split, spread evenly over each shard's val
    objects (shards in turn), with views fixed by seed (eval.harness.label_objects)."""
    from gpnet_ros.eval.harness import label_objects

    try:
        pool = label_objects(labels, objects, "val", views=views)
    except ValueError as exc:
        raise TrainingError(f"no validation objects in {labels}: {exc}") from exc
    by_shard: dict[str, list] = {}
    for o in pool:
        by_shard.setdefault(o.source, []).append(o)
    return _spread(list(by_shard.values()), count)


def fixed_views(obj, objects: Path, views: int) -> list[np.ndarray]:
    """``views`` views of a label-set object (object frame), fixed by its name, without noise
    (as the stored datasets rendered them), rendered once and cached in ``objects/views_train/``."""
    from gpnet_ros.sim.views import cached_views

    src = obj.render
    return cached_views(Path(objects) / "views_train" / f"{obj.name}_{views}.npz", obj.name, 1, src.mesh_path,
                        src.T_world_model, src.T_world_object, views)[0]


def _spread(pools: list[list], count: int) -> list:
    """Up to ``count`` items from the pools in turn, each pool's share spread evenly over it."""
    per = [count // len(pools) + (i < count % len(pools)) for i in range(len(pools))]
    out = []
    for pool, k in zip(pools, per, strict=True):
        idx = np.unique(np.linspace(0, len(pool) - 1, min(k, len(pool))).round().astype(int))
        out += [pool[i] for i in idx]
    return out


def validation_objects(roots: Sequence[Path], count: int, views: int) -> list:
    """Up to ``count`` objects of the datasets' val splits (first ``views`` views each), taken
    from the shards in turn and spread evenly over each shard's val objects, so that every
    source is in the validation metric. Raises TrainingError when no shard has a val split."""
    from gpnet_ros.eval.harness import dataset_objects

    pools = []
    for root in roots:
        try:
            pools.append(dataset_objects(root, "val", views=views))
        except ValueError:
            log.warning("%s has no val split: it gives no validation objects", root)
    if not pools:
        raise TrainingError(f"no validation objects: none of {[str(r) for r in roots]} has a val split "
                            f"(model selection never uses the test split; regenerate with --val-fraction > 0)")
    return _spread(pools, count)


def _config_changes(old: dict, new: dict, prefix: str = "") -> list[str]:
    """The dotted names of the model-config fields whose values differ, as ``name: old -> new``."""
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _config_changes(a, b, f"{prefix}{key}.")
        elif _tuplify(a) != _tuplify(b):
            out.append(f"{prefix}{key}: {_tuplify(a)} -> {_tuplify(b)}")
    return out


def _check_same_parameters(init: Path, loaded: dict, wanted: dict) -> None:
    """An --init checkpoint may differ from the model config in what has no weights (points,
    centroids, neighbourhoods), not in the parameters' names or shapes."""
    missing, extra = sorted(set(wanted) - set(loaded)), sorted(set(loaded) - set(wanted))
    shapes = [k for k in set(wanted) & set(loaded) if tuple(wanted[k].shape) != tuple(loaded[k].shape)]
    if missing or extra or shapes:
        raise ValueError(f"--init {init}: its weights do not fit the model config given "
                         f"(missing {missing[:3]}, unexpected {extra[:3]}, other shapes {sorted(shapes)[:3]})")


def _train(data: Path | Sequence[Path], out: Path, model_config: GPNetConfig, config: TrainConfig, device: str,
           resume: bool, progress: bool, init: Path | None, rank: int, world: int,
           objects_dir: Path | None = None) -> dict:

    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    dev = torch.device(device)
    roots = [Path(data)] if isinstance(data, (str, Path)) else [Path(d) for d in data]
    online = all(is_label_set(r) for r in roots)
    if not online and any(is_label_set(r) for r in roots):
        raise TrainingError("give either label sets (labels/...) or generated datasets, not both")
    objects, manifests = [], []
    if online:
        base = Path(objects_dir or Path("data") / "objects")
        val_objects = []
        for i, root in enumerate(roots):
            objects_dir = base / label_set_folder(root).name   # one folder per set, whichever shards are used
            objs, manifest = load_label_split(root, objects_dir, "train")
            if config.stored_views:
                for obj in objs:
                    obj.views = fixed_views(obj, objects_dir, config.stored_views)
            objects += objs
            manifests.append(manifest)
            share = config.val_objects // len(roots) + (i < config.val_objects % len(roots))
            if rank == 0 and share:
                val_objects += label_validation_objects(root, objects_dir, share, config.val_views)
    else:
        for root in roots:
            objs, manifest = load_split(root, "train")
            objects += objs
            manifests.append(manifest)
        val_objects = validation_objects(roots, config.val_objects, config.val_views) if rank == 0 else []
    model = GPNet(model_config).to(dev)
    optim = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay, foreach=True)
    if config.select_on not in VAL_METRICS or (config.select_on == "sim_success@10" and not config.val_sim):
        raise ValueError(f"select_on {config.select_on!r}: one of {', '.join(VAL_METRICS[:-1])}, "
                         f"or sim_success@10 with val_sim")
    start, history, best, elapsed = 0, [], {config.select_on: -1.0}, 0.0
    last, hist_path = out / "last.pt", out / "history.jsonl"
    init_info = None
    if init is not None and not (resume and last.is_file()):
        payload = read_checkpoint(Path(init), map_location=dev)
        changed = _config_changes(payload["config"], model_config.to_dict())
        _check_same_parameters(init, payload["state_dict"], model.state_dict())
        model.load_state_dict(payload["state_dict"])
        init_info = {"path": str(init), "step": payload.get("step"), "metrics": payload.get("metrics", {}),
                     "dataset": payload.get("dataset", {}), "config": payload["config"]}
        log.info("initialised from %s (step %s)%s", init, payload.get("step"),
                 f"; model config changed: {', '.join(changed)}" if changed else "")
    if resume and last.is_file():
        payload = read_checkpoint(last, map_location=dev)
        if payload["config"] != model_config.to_dict():
            raise ValueError(f"{last} was trained with another model config; use a new --out")
        model.load_state_dict(payload["state_dict"])
        if "optimizer" in payload:
            optim.load_state_dict(payload["optimizer"])
        else:  # gpnet_ros.training.prune: the weights and the schedule go on, Adam's moments restart
            log.warning("%s holds no optimiser state (a pruned checkpoint): Adam starts afresh at step %d",
                        last, payload["step"])
        start, best = payload["step"], payload.get("best", best)
        elapsed = payload.get("elapsed_s", 0.0)
        init_info = payload.get("init_from")
        if payload.get("sample_stream") != SAMPLE_STREAM:
            log.warning("%s comes from an older gpnet_ros: the rest of the run draws other batches", last)
        history = _kept_history(hist_path, start) if rank == 0 else []
        log.info("resumed from %s at step %d", last, start)
        stale = _stale_validations(start, best, config)
        if payload.get("stopped_early") and config.patience > 0 and stale >= config.patience:
            log.info("%s stopped early (%d validations without a better one, patience %d): nothing to resume",
                     last, stale, config.patience)
            return best if rank == 0 else {}
    if world > 1:  # every process must go on from the same step (one --out that all of them read)
        span = torch.tensor([start, -start], dtype=torch.int64, device=dev)
        torch.distributed.all_reduce(span, op=torch.distributed.ReduceOp.MAX)
        if int(span[0]) != -int(span[1]):
            raise TrainingError(f"the processes would start at different steps ({-int(span[1])}..{int(span[0])}): "
                                f"with --resume every process must read the same {last} (a shared --out)")
    # Under DDP every parameter must get a gradient on every process each step (a process whose
    # clouds have no regression rows would leave the heads without one and hang the all-reduce):
    # 0 * sum(parameters) adds exact zeros to the gradients and puts every parameter in the graph.
    net = torch.nn.parallel.DistributedDataParallel(model, device_ids=[dev.index] if dev.type == "cuda" else None) \
        if world > 1 else model
    dataset_info = {"path": ",".join(str(r.resolve()) for r in roots),
                    "manifest_id": "+".join(m["manifest_id"] for m in manifests), "train_objects": len(objects),
                    "val_objects": [o.name for o in val_objects],
                    "shards": [{"path": str(r.resolve()), "manifest_id": m["manifest_id"],
                                "counts": m.get("counts", {})} for r, m in zip(roots, manifests, strict=True)]}
    meta = {"dataset": dataset_info, "train_config": asdict(config), "init_from": init_info,
            "sample_stream": SAMPLE_STREAM, "world_size": world}
    per_rank = config.batch_size // world
    mine = range(rank * per_rank, (rank + 1) * per_rank)
    bar = Progress(range(start, config.steps), initial=start, total=config.steps, desc="train", unit="step",
                   disable=not progress or bool(rank))
    t0 = time.time() - elapsed  # elapsed_s counts on across resumes
    hist_file = None
    if rank == 0:  # rewritten atomically from the kept rows, then appended to line by line
        atomic_write_text(hist_path, "".join(json.dumps(h) + "\n" for h in history))
        hist_file = open(hist_path, "a", buffering=1)
    prefetch = SamplePrefetcher(objects, config.seed, config, model_config, mine, start, config.steps,
                                workers=config.render_workers) if online and not config.stored_views else None
    try:
        for step in bar:
            for g in optim.param_groups:
                g["lr"] = _lr(step, config)
            batch = prefetch.batch(step) if prefetch else _samples(objects, step, mine, config, model_config)
            losses = training_step(net, batch, config, dev)
            total = losses["total"]
            if world > 1:
                total = total + 0.0 * sum(p.sum() for p in model.parameters())
            optim.zero_grad(set_to_none=True)
            total.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip_norm)
            optim.step()
            if dev.type == "cpu":  # subnormal products slow CPU steps (gpnet_ros.model.tiny_weights)
                zero_tiny_weights(model)
            rec = {"step": step, **_global_means(losses, world, dev), "lr": _lr(step, config),
                   "elapsed_s": time.time() - t0}
            if prefetch:
                rec["data_wait_s"] = prefetch.waited_s
            done = step + 1
            if rank != 0:
                if done % config.val_every == 0 and _stop_together(False, world, dev):
                    break
                continue
            history.append(rec)
            hist_file.write(json.dumps(rec) + "\n")
            bar.set_postfix(loss=f"{rec['total']:.3f}", ap=f"{rec['ap']:.3f}", reg=f"{rec['reg']:.3f}",
                            cls=f"{rec['cls']:.3f}")
            stop = False
            if done % config.val_every == 0 or done == config.steps:
                metrics = validate(model, val_objects, config, device)
                history.append({"step": done, **metrics})
                hist_file.write(json.dumps({"step": done, **metrics}) + "\n")
                log.info("step %d validation %s", done, metrics)
                if metrics[config.select_on] > best.get(config.select_on, -1.0):
                    best = {**metrics, "step": done}
                    save_checkpoint(out / "best.pt", model, {**meta, "metrics": best, "step": done})
                stale = _stale_validations(done, best, config)
                stop = config.patience > 0 and stale >= config.patience
                if done % config.val_every == 0:
                    stop = _stop_together(stop, world, dev)
                if stop:
                    log.info("step %d: %d validations without a better %s (best %.4f at step %d): stopping",
                             done, stale, config.select_on, best[config.select_on], best["step"])
            if done % config.checkpoint_every == 0 or done == config.steps or stop:
                save_checkpoint(last, model, {**meta, "optimizer": optim.state_dict(), "step": done, "best": best,
                                              "elapsed_s": time.time() - t0, "stopped_early": stop})
                plot_curves(history, out / "curves.png")
            if stop:
                break
        if world > 1:  # every process ends here together, after rank 0's last write
            torch.distributed.barrier()
    finally:
        if hist_file:
            hist_file.close()
        if prefetch:
            prefetch.close()
    return best if rank == 0 else {}
