"""A checkpoint that differs from another only in fields without weights (the contact points
sampled per cloud, how they are drawn, how many a contact head keeps): the weights, dataset and
training record are copied, the config changes, and ``derived_from`` records the source file,
its sha256, what changed and why.

Usage: .venv/bin/python scripts/derive_model.py SRC OUT [--contacts N] [--contact-sampling fps]
       [--contact-keep K] --why "TEXT"
(e.g. checkpoints/v3/gpnet_v3/best.pt with 64 contacts, evaluated on 2026-12-22 and not shipped:
models/README.md).
"""
from __future__ import annotations

import argparse
import hashlib
from pathlib import Path


def derive(src: Path, out: Path, contacts: int | None, why: str, contact_sampling: str | None = None,
           contact_keep: int | None = None) -> dict:
    """Write ``out`` from ``src`` with ``contacts``, ``contact_sampling`` and ``contact_keep`` (those
    not None) in its config; returns the new payload."""
    from gpnet_ros.model.checkpoint import load_model, read_checkpoint, write_payload
    from gpnet_ros.model.gpnet import GPNetConfig

    payload = read_checkpoint(src)
    old = GPNetConfig.from_dict(payload["config"])   # older files leave fields out (their default)
    new = {k: v for k, v in (("contacts", contacts), ("contact_sampling", contact_sampling),
                             ("contact_keep", contact_keep)) if v is not None}
    if not new:
        raise ValueError("nothing to change: give --contacts, --contact-sampling or --contact-keep")
    GPNetConfig.from_dict({**payload["config"], **new})   # a bad value is refused before writing
    payload["config"] = {**payload["config"], **new}
    payload["derived_from"] = {"path": str(src), "sha256": hashlib.sha256(Path(src).read_bytes()).hexdigest(),
                               "changed": {k: [getattr(old, k), v] for k, v in new.items()}, "why": why}
    write_payload(out, payload)
    load_model(out)   # it loads, weights and config agree
    return payload


def main() -> int:
    from gpnet_ros.model.gpnet import CONTACT_SAMPLING

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("src", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--contacts", type=int, default=None, help="contact points sampled per cloud")
    p.add_argument("--contact-sampling", choices=CONTACT_SAMPLING, default=None,
                   help="how the contacts are drawn (default: as in SRC)")
    p.add_argument("--contact-keep", type=int, default=None,
                   help="contacts the model's contact head keeps of those sampled (0: all)")
    p.add_argument("--why", required=True)
    args = p.parse_args()
    payload = derive(args.src, args.out, args.contacts, args.why, args.contact_sampling, args.contact_keep)
    print(f"wrote {args.out}: {payload['derived_from']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
