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
The run's parts: its config (training.train_config), training and validation objects and each
step's batch (training.train_data), restore and checkpoints (training.checkpointing).

Deviation from the paper, on purpose: Adam (lr 1e-3, cosine decay, weight decay 1e-4) instead
of SGD lr 1e-3 / momentum 0.9 — a CPU budget of a few thousand steps needs the faster optimiser
(the official code also uses Adam, at 1e-4).
"""
from __future__ import annotations

import fcntl
import logging
import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from gpnet_ros.core.figures import pyplot, save_figure
from gpnet_ros.core.progress import Progress
from gpnet_ros.model.checkpoint import save_checkpoint
from gpnet_ros.model.gpnet import GPNet, GPNetConfig
from gpnet_ros.model.losses import antipodal_loss, classification_loss, regression_loss
from gpnet_ros.model.tiny_weights import zero_tiny_weights
from gpnet_ros.model.training_data import CloudSample, classification_labels
from gpnet_ros.training.checkpointing import (
    HistoryLog,
    RunState,
    check_same_start,
    restore,
    save_last,
    stale_validations,
)
from gpnet_ros.training.online_views import OnlineViewConfig, SamplePrefetcher
from gpnet_ros.training.train_config import VAL_METRICS, TrainConfig, TrainingError, check_select_on
from gpnet_ros.training.train_data import SAMPLE_STREAM, TrainingData, draw_batch, load_training_data

log = logging.getLogger(__name__)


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


@dataclass
class _Run:
    """What the steps of one process's training run work with."""

    model: GPNet
    net: torch.nn.Module              # model, or its DistributedDataParallel wrapper
    optim: torch.optim.Optimizer
    model_config: GPNetConfig
    config: TrainConfig
    device: str
    dev: torch.device
    rank: int
    world: int
    out: Path
    data: TrainingData
    mine: range                       # this process's clouds of each global batch
    meta: dict                        # the checkpoints' dataset, config and init records
    state: RunState                   # best validation so far kept up to date
    t0: float                         # time.time() at step 0: elapsed_s counts on across resumes


def _train(data: Path | Sequence[Path], out: Path, model_config: GPNetConfig, config: TrainConfig, device: str,
           resume: bool, progress: bool, init: Path | None, rank: int, world: int,
           objects_dir: Path | None = None) -> dict:
    """:func:`train` in one process (DDP rank ``rank`` of ``world``), its run folder claimed."""
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    dev = torch.device(device)
    sets = load_training_data(data, objects_dir, config, rank)
    model = GPNet(model_config).to(dev)
    optim = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay, foreach=True)
    check_select_on(config)
    state = restore(model, optim, out, model_config, config, init, resume, rank, dev)
    if state.finished:
        return state.best if rank == 0 else {}
    if world > 1:
        check_same_start(state.start, dev, out / "last.pt")
    net = torch.nn.parallel.DistributedDataParallel(model, device_ids=[dev.index] if dev.type == "cuda" else None) \
        if world > 1 else model
    meta = {"dataset": sets.info(), "train_config": asdict(config), "init_from": state.init_info,
            "sample_stream": SAMPLE_STREAM, "world_size": world}
    per_rank = config.batch_size // world
    mine = range(rank * per_rank, (rank + 1) * per_rank)
    bar = Progress(range(state.start, config.steps), initial=state.start, total=config.steps, desc="train",
                   unit="step", disable=not progress or bool(rank))
    run = _Run(model, net, optim, model_config, config, device, dev, rank, world, out, sets, mine, meta, state,
               time.time() - state.elapsed)
    history = HistoryLog(out / "history.jsonl", state.history) if rank == 0 else None
    prefetch = SamplePrefetcher(sets.objects, config.seed, config, model_config, mine, state.start, config.steps,
                                views=OnlineViewConfig(cameras=tuple(config.view_cameras),
                                                      extrinsic_error=tuple(config.view_extrinsic_error)),
                                workers=config.render_workers) if sets.online and not config.stored_views else None
    try:
        _steps(run, bar, history, prefetch)
    finally:
        if history:
            history.close()
        if prefetch:
            prefetch.close()
    return run.state.best if rank == 0 else {}


def _steps(run: _Run, bar: Progress, history: HistoryLog | None, prefetch: SamplePrefetcher | None) -> None:
    """The steps of ``bar`` (what is left of the run): rank 0 records each one, validates and
    writes the checkpoints; every process stops together when rank 0 stops early."""
    config = run.config
    for step in bar:
        batch = prefetch.batch(step) if prefetch else draw_batch(run.data.objects, step, run.mine, config,
                                                                 run.model_config)
        losses = _optimise(run, batch, step)
        rec = {"step": step, **_global_means(losses, run.world, run.dev), "lr": _lr(step, config),
               "elapsed_s": time.time() - run.t0}
        if prefetch:
            rec["data_wait_s"] = prefetch.waited_s
        done = step + 1
        if run.rank != 0:
            if done % config.val_every == 0 and _stop_together(False, run.world, run.dev):
                break
            continue
        history.append(rec)
        bar.set_postfix(loss=f"{rec['total']:.3f}", ap=f"{rec['ap']:.3f}", reg=f"{rec['reg']:.3f}",
                        cls=f"{rec['cls']:.3f}")
        stop = _validate_at(run, done, history) if done % config.val_every == 0 or done == config.steps else False
        if done % config.checkpoint_every == 0 or done == config.steps or stop:
            save_last(run.out / "last.pt", run.model, run.optim, run.meta, done, run.state.best,
                      time.time() - run.t0, stop)
            plot_curves(history.rows, run.out / "curves.png")
        if stop:
            break
    if run.world > 1:  # every process ends here together, after rank 0's last write
        torch.distributed.barrier()


def _optimise(run: _Run, batch: list[CloudSample], step: int) -> dict:
    """One optimiser step on this process's ``batch`` of step ``step``; returns its losses."""
    for g in run.optim.param_groups:
        g["lr"] = _lr(step, run.config)
    losses = training_step(run.net, batch, run.config, run.dev)
    total = losses["total"]
    # Under DDP every parameter must get a gradient on every process each step (a process whose
    # clouds have no regression rows would leave the heads without one and hang the all-reduce):
    # 0 * sum(parameters) adds exact zeros to the gradients and puts every parameter in the graph.
    if run.world > 1:
        total = total + 0.0 * sum(p.sum() for p in run.model.parameters())
    run.optim.zero_grad(set_to_none=True)
    total.backward()
    torch.nn.utils.clip_grad_norm_(run.model.parameters(), run.config.grad_clip_norm)
    run.optim.step()
    if run.dev.type == "cpu":  # subnormal products slow CPU steps (gpnet_ros.model.tiny_weights)
        zero_tiny_weights(run.model)
    return losses


def _validate_at(run: _Run, done: int, history: HistoryLog) -> bool:
    """Rank 0's validation after ``done`` steps: history row, log line, best.pt on a new best.
    Returns whether to stop early (shared with the other processes at ``val_every`` steps)."""
    config, state = run.config, run.state
    metrics = validate(run.model, run.data.val_objects, config, run.device)
    history.append({"step": done, **metrics})
    log.info("step %d validation %s", done, metrics)
    if metrics[config.select_on] > state.best.get(config.select_on, -1.0):
        state.best = {**metrics, "step": done}
        save_checkpoint(run.out / "best.pt", run.model, {**run.meta, "metrics": state.best, "step": done})
    stale = stale_validations(done, state.best, config)
    stop = config.patience > 0 and stale >= config.patience
    if done % config.val_every == 0:
        stop = _stop_together(stop, run.world, run.dev)
    if stop:
        log.info("step %d: %d validations without a better %s (best %.4f at step %d): stopping",
                 done, stale, config.select_on, state.best[config.select_on], state.best["step"])
    return stop
