"""Train a contact head for a shipped GPNet checkpoint (gpnet_ros.training.contact_head) and write
the checkpoint with it: the teacher's weights, config and records, plus the head, its
``contact_head`` / ``contact_keep`` config fields and a ``contact_head`` record.

Usage: .venv/bin/python scripts/train_contact_head.py TEACHER OUT [--labels labels/gpnet_v2]
       [--objects data/objects] [--keep 64] [--hidden 64] [--views 2] [--points 128] [--epochs 20]
(e.g. models/gpnet.pt -> runs/contact_head/gpnet_ch64.pt; about 15 min on the 2-core machine).
Only the label sets' training objects train it and their validation objects measure it; the
test split is never read.
"""
from __future__ import annotations

import argparse
import logging
from pathlib import Path


def main() -> int:
    from gpnet_ros.model.checkpoint import load_model, write_payload
    from gpnet_ros.model.training_data import load_label_split
    from gpnet_ros.training.contact_head import ContactHeadConfig, train_contact_head

    d = ContactHeadConfig()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("teacher", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--labels", type=Path, default=Path("labels/gpnet_v2"))
    p.add_argument("--objects", type=Path, default=Path("data/objects"))
    p.add_argument("--keep", type=int, default=d.keep)
    p.add_argument("--hidden", type=int, default=d.hidden)
    p.add_argument("--views", type=int, default=d.views_per_object)
    p.add_argument("--points", type=int, default=d.points_per_view)
    p.add_argument("--epochs", type=int, default=d.epochs)
    p.add_argument("--val-objects", type=int, default=d.val_objects)
    p.add_argument("--train-objects", type=int, default=0,
                   help="train on this many of the training objects, evenly spaced (0: all; for a quick trial)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    import numpy as np
    import torch

    torch.set_num_threads(args.threads)
    config = ContactHeadConfig(hidden=args.hidden, keep=args.keep, views_per_object=args.views,
                               points_per_view=args.points, epochs=args.epochs, val_objects=args.val_objects,
                               seed=args.seed)
    train, manifest = load_label_split(args.labels, args.objects, "train")
    val, _ = load_label_split(args.labels, args.objects, "val")
    if 0 < args.train_objects < len(train):
        train = [train[i] for i in np.linspace(0, len(train) - 1, args.train_objects).round().astype(int)]
    dataset = {"labels": str(args.labels), "manifest_id": manifest.get("manifest_id"),
               "train_objects": len(train), "val_objects": min(len(val), config.val_objects)}
    payload = train_contact_head(args.teacher, train, val, config, dataset)
    write_payload(args.out, payload)
    load_model(args.out)   # it loads: weights and config agree
    print(f"wrote {args.out}: validation {payload['contact_head']['validation']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
