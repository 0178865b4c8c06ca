"""Where a GPNet training run starts from and what it leaves behind: restore, history, last.pt.

:func:`restore` gives the :class:`RunState` a run goes on from: the weights of an ``--init``
checkpoint (fine-tuning: same parameters, fresh optimiser and schedule) or, with ``--resume``,
everything ``<out>/last.pt`` holds (weights, Adam's moments, step, best validation, elapsed
time), which wins over ``--init``. ``history.jsonl`` keeps exactly the rows the resumed
checkpoint covers (:class:`HistoryLog`), so a run killed at any moment and resumed has each
step's row once. Checkpoints are written atomically (gpnet_ros.model.checkpoint).
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import torch

from gpnet_ros.core.atomic_io import atomic_write_text
from gpnet_ros.model.checkpoint import read_checkpoint, save_checkpoint
from gpnet_ros.model.gpnet import GPNet, GPNetConfig, _tuplify
from gpnet_ros.training.train_config import TrainConfig, TrainingError
from gpnet_ros.training.train_data import SAMPLE_STREAM

# the training run's log lines keep the logger name they have always had
log = logging.getLogger("gpnet_ros.training.train")


@dataclass
class RunState:
    """What a run goes on from: first ``start`` step, the history rows kept (rank 0), the best
    validation so far (``best[select_on]``, ``best["step"]``), seconds trained before, the
    ``--init`` record; ``finished``: last.pt stopped early and the patience still says stop."""

    start: int
    history: list[dict]
    best: dict
    elapsed: float
    init_info: dict | None
    finished: bool = False


def restore(model: GPNet, optim: torch.optim.Optimizer, out: Path, model_config: GPNetConfig, config: TrainConfig,
            init: Path | None, resume: bool, rank: int, dev: torch.device) -> RunState:
    """Load ``init`` or (``resume``) ``out/last.pt`` into ``model`` and ``optim``; a fresh run
    without either starts at step 0."""
    last = out / "last.pt"
    state = RunState(0, [], {config.select_on: -1.0}, 0.0, None)
    if init is not None and not (resume and last.is_file()):
        state.init_info = _initialise(model, init, model_config, dev)
    if resume and last.is_file():
        _resume(model, optim, last, out / "history.jsonl", model_config, config, rank, dev, state)
    return state


def _initialise(model: GPNet, init: Path, model_config: GPNetConfig, dev: torch.device) -> dict:
    """Weights from the ``--init`` checkpoint; returns the record the run's checkpoints keep of it."""
    payload = read_checkpoint(Path(init), map_location=dev)
    changed = _config_changes(payload["config"], model_config.to_dict())
    weights = payload["state_dict"]
    if model.contact_head is None and any(k.startswith("contact_head.") for k in weights):
        # the head ranks contacts for the init file's weights, which training changes: left out
        # (a trained model gets its own: scripts/train_contact_head.py)
        weights = {k: v for k, v in weights.items() if not k.startswith("contact_head.")}
        log.info("--init %s: its contact head is left out", init)
    _check_same_parameters(init, weights, model.state_dict())
    model.load_state_dict(weights)
    init_info = {"path": str(init), "step": payload.get("step"), "metrics": payload.get("metrics", {}),
                 "dataset": payload.get("dataset", {}), "config": payload["config"]}
    log.info("initialised from %s (step %s)%s", init, payload.get("step"),
             f"; model config changed: {', '.join(changed)}" if changed else "")
    return init_info


def _resume(model: GPNet, optim: torch.optim.Optimizer, last: Path, hist_path: Path, model_config: GPNetConfig,
            config: TrainConfig, rank: int, dev: torch.device, state: RunState) -> None:
    """Everything ``last`` holds into ``model``, ``optim`` and ``state``."""
    payload = read_checkpoint(last, map_location=dev)
    if payload["config"] != model_config.to_dict():
        raise ValueError(f"{last} was trained with another model config; use a new --out")
    model.load_state_dict(payload["state_dict"])
    if "optimizer" in payload:
        optim.load_state_dict(payload["optimizer"])
    else:  # gpnet_ros.training.prune: the weights and the schedule go on, Adam's moments restart
        log.warning("%s holds no optimiser state (a pruned checkpoint): Adam starts afresh at step %d",
                    last, payload["step"])
    state.start, state.best = payload["step"], payload.get("best", state.best)
    state.elapsed = payload.get("elapsed_s", 0.0)
    state.init_info = payload.get("init_from")
    if payload.get("sample_stream") != SAMPLE_STREAM:
        log.warning("%s comes from an older gpnet_ros: the rest of the run draws other batches", last)
    state.history = _kept_history(hist_path, state.start) if rank == 0 else []
    log.info("resumed from %s at step %d", last, state.start)
    stale = stale_validations(state.start, state.best, config)
    if payload.get("stopped_early") and config.patience > 0 and stale >= config.patience:
        log.info("%s stopped early (%d validations without a better one, patience %d): nothing to resume",
                 last, stale, config.patience)
        state.finished = True


def check_same_start(start: int, dev: torch.device, last: Path) -> None:
    """Under DDP, raise TrainingError unless every process goes on from the same step (one
    ``--out`` that all of them read)."""
    span = torch.tensor([start, -start], dtype=torch.int64, device=dev)
    torch.distributed.all_reduce(span, op=torch.distributed.ReduceOp.MAX)
    if int(span[0]) != -int(span[1]):
        raise TrainingError(f"the processes would start at different steps ({-int(span[1])}..{int(span[0])}): "
                            f"with --resume every process must read the same {last} (a shared --out)")


def stale_validations(step: int, best: dict, config: TrainConfig) -> int:
    """Validations since the best one, at step ``step``."""
    return (step - best.get("step", 0)) // config.val_every


def save_last(last: Path, model: GPNet, optim: torch.optim.Optimizer, meta: dict, step: int, best: dict,
              elapsed_s: float, stopped_early: bool) -> None:
    """``last``: what :func:`restore` resumes from after ``step`` steps (``meta``: the run's
    dataset, config and init records)."""
    save_checkpoint(last, model, {**meta, "optimizer": optim.state_dict(), "step": step, "best": best,
                                  "elapsed_s": elapsed_s, "stopped_early": stopped_early})


class HistoryLog:
    """``history.jsonl`` of a run (rank 0): the ``rows`` kept on resume rewritten atomically,
    then appended to line by line as the run goes on; ``rows`` stay in memory for the curves."""

    def __init__(self, path: Path, rows: list[dict]) -> None:
        atomic_write_text(path, "".join(json.dumps(h) + "\n" for h in rows))
        self.rows = rows
        self._file = open(path, "a", buffering=1)

    def append(self, row: dict) -> None:
        self.rows.append(row)
        self._file.write(json.dumps(row) + "\n")

    def close(self) -> None:
        self._file.close()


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
