"""``gpnet train``: train GPNet on a dataset (see gpnet_ros.training.train)."""
from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train GPNet (resumable, checkpoints, validation, curves)")
    p.add_argument("--data", type=Path, required=True, nargs="+",
                   help="dataset folder(s) (manifest.json each): several are pooled (shards); or one committed "
                        "or more committed label sets (labels/gpnet_v2, your own): views are rendered online")
    p.add_argument("--objects", type=Path, default=None,
                   help="with label sets: objects are rebuilt into OBJECTS/<set> (default data/objects)")
    p.add_argument("--config", type=Path, default=None, help="YAML with model: and train: sections")
    p.add_argument("--out", type=Path, required=True, help="run folder (last.pt, best.pt, curves.png)")
    p.add_argument("--resume", action="store_true", help="continue from <out>/last.pt")
    p.add_argument("--init", type=Path, default=None,
                   help="start from this checkpoint's weights (their shapes must fit the model config; points, "
                        "centroids and neighbourhoods may differ), fresh optimiser and schedule")
    p.add_argument("--device", default="cpu", help="cpu, cuda, cuda:N")
    p.add_argument("--naive", action="store_true", help="train GPNet-Naive")
    p.add_argument("--steps", type=int, default=None, help="override train.steps")
    p.add_argument("--threads", type=int, default=None, help="override train.threads (torch CPU threads)")
    p.add_argument("--train-fraction", type=float, default=None,
                   help="override train.train_fraction: train on this share of the training objects (0-1]")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from gpnet_ros.data.storage import DatasetError
    from gpnet_ros.model.checkpoint import CheckpointError
    from gpnet_ros.training.train import train
    from gpnet_ros.training.train_config import TrainingError, load_config

    try:
        model_config, train_config = load_config(args.config)
    except (OSError, ValueError) as exc:
        print(f"gpnet train: error: {exc}", file=sys.stderr)
        return 2
    if args.naive:
        model_config = replace(model_config, naive=True)
    if args.steps is not None:
        train_config = replace(train_config, steps=args.steps)
    if args.threads is not None:
        train_config = replace(train_config, threads=args.threads)
    if args.train_fraction is not None:
        try:
            train_config = replace(train_config, train_fraction=args.train_fraction)
        except ValueError as exc:
            print(f"gpnet train: error: {exc}", file=sys.stderr)
            return 2
    if args.init is not None and not args.init.is_file():
        print(f"gpnet train: --init {args.init}: no such checkpoint")
        return 2
    try:
        best = train(args.data, args.out, model_config, train_config, device=args.device, resume=args.resume,
                     init=args.init, objects=args.objects)
    except (CheckpointError, DatasetError, TrainingError, ValueError) as exc:
        print(f"gpnet train: error: {exc}", file=sys.stderr)
        return 2
    rank = int(os.environ.get("RANK", "0"))
    if rank == 0:
        print(f"best validation: {best}")
    else:  # torchrun: rank 0 alone validates and writes
        print(f"rank {rank}: done")
    return 0
