"""Self-describing GPNet checkpoints: model config, weights, the dataset it was trained on
(manifest id), metrics and training state. Loading names the problem when a file is missing,
truncated or incompatible, and refuses a file that holds anything but tensors and plain values
(torch.load with weights_only=True: unpickling arbitrary objects can run code)."""
from __future__ import annotations

import io
import pickle
from pathlib import Path

import torch

from gpnet_ros.core.atomic_io import atomic_write_bytes
from gpnet_ros.model.gpnet import GPNet, GPNetConfig
from gpnet_ros.model.tiny_weights import zero_tiny_weights

FORMAT = "gpnet_ros.gpnet"
VERSION = 1


class CheckpointError(RuntimeError):
    """A checkpoint file cannot be used; the message says which file and why."""


def save_checkpoint(path: Path, model: GPNet, extra: dict | None = None) -> Path:
    """Atomically write ``path`` (temporary file in the same folder, fsync, ``os.replace``), so a
    kill at any moment leaves the previous file or the new one, never half of one. ``extra``:
    dataset, metrics, optimizer/step state, ... (anything torch.save can store)."""
    model = getattr(model, "module", model)  # unwrap DistributedDataParallel
    return write_payload(path, {"format": FORMAT, "version": VERSION, "config": model.config.to_dict(),
                                "state_dict": model.state_dict(), **(extra or {})})


def write_payload(path: Path, payload: dict) -> Path:
    """Atomically write a checkpoint payload as read by :func:`read_checkpoint`."""
    buf = io.BytesIO()
    torch.save(payload, buf)
    return atomic_write_bytes(Path(path), buf.getvalue())


def read_checkpoint(path: Path, map_location="cpu") -> dict:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"GPNet checkpoint {path} does not exist")
    try:
        # weights_only: tensors and plain types only; a pickle that would build any other object
        # (and so could run code: model_path is settable over DDS) is refused, never executed
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(f"GPNet checkpoint {path} holds objects other than tensors and plain values "
                              f"(refused: loading it could run code): {_first_line(exc)}") from exc
    except Exception as exc:  # truncated zip, ...
        raise CheckpointError(f"GPNet checkpoint {path} is truncated or corrupt "
                              f"({exc.__class__.__name__}: {_first_line(exc)})") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a gpnet_ros GPNet checkpoint")
    if payload.get("version") != VERSION:
        raise CheckpointError(f"{path} has checkpoint version {payload.get('version')}; this gpnet_ros reads {VERSION}")
    return payload


def _first_line(exc: Exception) -> str:
    return (str(exc).strip().splitlines() or [""])[0]


def load_model(path: Path, map_location="cpu") -> tuple[GPNet, dict]:
    """The model rebuilt from the checkpoint's own config, weights loaded, in eval mode, with
    weights below 1e-20 set to 0 (see gpnet_ros.model.tiny_weights: they change no output and
    slow CPU inference); and the checkpoint payload (metrics, dataset, ...)."""
    payload = read_checkpoint(path, map_location)
    try:
        model = GPNet(GPNetConfig.from_dict(payload["config"]))
        model.load_state_dict(payload["state_dict"])
    except (KeyError, TypeError, RuntimeError) as exc:
        raise CheckpointError(f"GPNet checkpoint {path} does not match this version of the model: {exc}") from exc
    zero_tiny_weights(model)
    model.to(map_location if isinstance(map_location, (str, torch.device)) else "cpu").eval()
    return model, payload
