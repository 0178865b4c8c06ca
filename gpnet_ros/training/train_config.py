"""What a GPNet training run is told: :class:`TrainConfig`, read with the model config from YAML.

``gpnet train --config config/gpnet.yaml`` reads the file's ``model:`` and ``train:`` sections
(:func:`load_config`); keys a file leaves out keep their defaults, nested model sections key by
key. Kept apart from the loop (gpnet_ros.training.train) so that the modules the loop is built
from (train_data, checkpointing) share the config and :class:`TrainingError` without a
circular import.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from gpnet_ros.model.gpnet import GPNetConfig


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
    view_cameras: tuple = ()       # camera presets the online views draw from, one per view (docs/CAMERAS.md;
                                   # e.g. [ideal, d435@424x240, dex]); () = the cell camera with 1 mm noise
    view_extrinsic_error: tuple = ()  # (M, DEG): each online view's cloud carried through a hand-eye error
                                   # drawn uniformly up to M metres and DEG degrees, random axes (labels kept)
    train_fraction: float = 1.0    # train on this share of each set's training objects (a learning curve):
                                   # the first by a hash of their names, so a smaller share is inside a larger

    def __post_init__(self) -> None:
        from gpnet_ros.sim.depth_camera import camera_model

        for name in self.view_cameras:
            camera_model(str(name))    # ValueError naming the presets for an unknown one
        if not 0.0 < self.train_fraction <= 1.0:
            raise ValueError(f"train_fraction must be in (0, 1], got {self.train_fraction}")
        if self.view_extrinsic_error and (len(self.view_extrinsic_error) != 2
                                          or min(self.view_extrinsic_error) < 0):
            raise ValueError(f"view_extrinsic_error must be (metres, degrees) >= 0, got {self.view_extrinsic_error}")
    stored_views: int = 0          # label sets: 0 renders every cloud online; N > 0 renders N fixed views per
                                   # object once (no noise, cached) and trains on those: the stored-views baseline


#: What validate() reports; select_on picks one of them.
VAL_METRICS = ("success@10", "success@100", "coverage@100", "sim_success@10")


def check_select_on(config: TrainConfig) -> None:
    """Raise ValueError unless ``config.select_on`` names a metric that validation reports."""
    if config.select_on not in VAL_METRICS or (config.select_on == "sim_success@10" and not config.val_sim):
        raise ValueError(f"select_on {config.select_on!r}: one of {', '.join(VAL_METRICS[:-1])}, "
                         f"or sim_success@10 with val_sim")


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
    train = dict(raw.get("train") or {})
    if "view_cameras" in train:
        train["view_cameras"] = tuple(str(c) for c in train["view_cameras"] or ())
    if "view_extrinsic_error" in train:
        train["view_extrinsic_error"] = tuple(float(v) for v in train["view_extrinsic_error"] or ())
    return model, TrainConfig(**train)


def _merged(defaults: dict, given: dict) -> dict:
    """``defaults`` with ``given``'s keys replaced, nested sections (backbone, proposals) key by
    key: a file that names ``backbone: {npoints: ...}`` keeps the default backbone's widths."""
    out = dict(defaults)
    for key, value in given.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out
