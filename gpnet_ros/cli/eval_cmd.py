"""``gpnet eval``: planners side by side on a dataset split and/or mesh/URDF objects."""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np


def add_parser(sub) -> None:
    from gpnet_ros.cli.protocol_cmd import camera_argument

    p = sub.add_parser("eval", help="rule-based and simulation success/coverage@k%% of planners")
    p.add_argument("--planner", action="append", default=[], help="planner name (repeatable)")
    p.add_argument("--data", type=Path, default=None, nargs="+",
                   help="dataset folder(s) (with manifest.json) or committed label sets (labels/...: views fixed "
                        "by seed, rendered once and cached); the split's objects of each, one after another")
    p.add_argument("--objects", type=Path, default=Path("data/objects"),
                   help="label sets: their objects are rebuilt into OBJECTS/<set>")
    p.add_argument("--split", default="test", help="train, val or test")
    p.add_argument("--max-objects", type=int, default=None,
                   help="at most this many of the split's objects, spread evenly over them")
    p.add_argument("--object", action="append", default=[],
                   help="an object to evaluate on (repeatable): a mesh (.obj/.stl/.ply), URDF or object .json, "
                        "'pybullet_data/<path>', or 'category:seed' (procedural), as gpnet protocol takes them")
    p.add_argument("--views", type=int, default=4, help="views per object")
    p.add_argument("--camera", type=camera_argument, default=None, metavar="NAME",
                   help="render the views through a camera model (docs/CAMERAS.md: d435, d415, d455, dex, ideal, "
                        "NAME@WxH); default: noise-free views at the cell camera's intrinsics. Label sets and "
                        "--object files only (a dataset's views are stored)")
    p.add_argument("--max-grasps", type=int, default=50, help="predictions kept per view after NMS")
    p.add_argument("--no-sim", action="store_true", help="skip simulation trials")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-viewpoint", action="store_true",
                   help="do not tell the planners where the camera was (no occlusion check)")
    p.add_argument("--out", type=Path, required=True, help="folder for results.json, table.md, plot.png")
    p.add_argument("--title", default="")
    p.add_argument("--model", type=Path, default=None,
                   help="GPNet checkpoint for the gpnet / gpnet_table_only planners (default: the shipped model)")
    p.add_argument("--naive-model", type=Path, default=None,
                   help="GPNet-Naive checkpoint for the gpnet_naive planner (default: the shipped one)")
    p.add_argument("--checkpoint", action="append", default=[], metavar="NAME=PATH",
                   help="another GPNet planner named NAME from checkpoint PATH (repeatable; e.g. "
                        "gpnet_v3=runs/gpnet_v3/best.pt): evaluated on the same views and trials")
    p.add_argument("--contacts", action="append", default=[], metavar="NAME=N",
                   help="contact points the --checkpoint planner NAME samples per cloud (default: its model's "
                        "`contacts`); fewer proposals, less time")
    p.set_defaults(func=_run)
    p = sub.add_parser("compare", help="paired differences of planners evaluated on the same views (gpnet eval "
                                       "runs), with 95%% intervals and the set's resolution")
    p.add_argument("reference", metavar="RESULTS:PLANNER", help="e.g. runs/val8/results.json:gpnet")
    p.add_argument("others", metavar="RESULTS:PLANNER", nargs="+", help="each minus the reference")
    p.add_argument("--metric", default="sim_success", choices=("sim_success", "rule_success", "rule_coverage"))
    p.add_argument("--k", type=int, default=10, help="the rate@k%% compared (default 10)")
    p.set_defaults(func=_compare)


def _compare(args: argparse.Namespace) -> int:
    from gpnet_ros.eval.compare import CompareError, compare, comparison_table, load_rates

    try:
        ref = load_rates(args.reference, args.metric, args.k)
        rows = [compare(load_rates(o, args.metric, args.k), ref) for o in args.others]
    except CompareError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.metric}@{args.k}%, mean over objects; 95% bootstrap interval over objects (2000 resamples)")
    print(comparison_table(rows))
    return 0


def _checkpoint_planner(name: str, path: Path, contacts: int | None = None):
    """A factory of the GPNet planner named ``name`` with the checkpoint at ``path`` (sampling
    ``contacts`` contact points; None: its model's number)."""
    def make():
        from gpnet_ros.planning.gpnet_planner import GPNetPlanner

        return GPNetPlanner.from_checkpoint(path, name=name, num_contacts=contacts)

    return make


def _run(args: argparse.Namespace) -> int:
    with tempfile.TemporaryDirectory(prefix="gpnet_eval_objects_") as cache:   # the --object objects, removed after
        return _run_in(args, Path(cache))


def _stored_views(root: Path, args: argparse.Namespace) -> list:
    """A generated dataset's objects with its stored views (ValueError with --camera)."""
    from gpnet_ros.eval.harness import dataset_objects

    if args.camera is not None:
        raise ValueError(f"--camera: {root} is a dataset with stored views; give a label set (labels/...) or --object")
    return dataset_objects(root, args.split, args.views)


def _run_in(args: argparse.Namespace, cache: Path) -> int:
    from gpnet_ros.cli.checkpoint_specs import parse_contacts
    from gpnet_ros.data.labels import is_label_set, label_set_folder
    from gpnet_ros.data.storage import DatasetError
    from gpnet_ros.eval.harness import EvalConfig, evaluate, file_objects, label_objects
    from gpnet_ros.eval.report import markdown_table, write_report
    from gpnet_ros.planning.registry import available_planners

    for flag, path in (("--model", args.model), ("--naive-model", args.naive_model)):
        if path is not None and not path.is_file():
            print(f"error: {flag} {path} is not a file", file=sys.stderr)
            return 2
    registry = available_planners(str(args.model) if args.model else None,
                                  naive_model_path=str(args.naive_model) if args.naive_model else None)
    contacts = parse_contacts(args.contacts, [c.partition("=")[0] for c in args.checkpoint])
    if isinstance(contacts, str):
        print(f"error: {contacts}", file=sys.stderr)
        return 2
    for spec in args.checkpoint:
        name, sep, path = spec.partition("=")
        if not sep or not name or not Path(path).is_file() or name in registry:
            print(f"error: --checkpoint wants NEWNAME=PATH of a checkpoint, got {spec!r}", file=sys.stderr)
            return 2
        registry[name] = _checkpoint_planner(name, Path(path), contacts.get(name))
    names = (args.planner or ([] if args.checkpoint else ["random"])) + \
        [s.partition("=")[0] for s in args.checkpoint]
    unknown = [n for n in names if n not in registry]
    if unknown:
        print(f"error: unknown planner(s) {unknown}; available: {sorted(registry)}", file=sys.stderr)
        return 2
    if args.data is None and not args.object:
        print("error: give --data DIR and/or --object PATH", file=sys.stderr)
        return 2
    config = EvalConfig(views_per_object=args.views, max_grasps=args.max_grasps, sim=not args.no_sim, seed=args.seed,
                        viewpoint=not args.no_viewpoint)
    planners = {n: registry[n]() for n in names}
    sections = []
    if args.data is not None:
        try:
            objects = [o for root in args.data for o in (
                label_objects(root, args.objects / label_set_folder(root).name, args.split, args.views, args.camera)
                if is_label_set(root)
                else _stored_views(root, args))]
        except (ValueError, RuntimeError, DatasetError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if args.max_objects is not None and len(objects) > args.max_objects:
            pick = np.unique(np.linspace(0, len(objects) - 1, max(args.max_objects, 1)).round().astype(int))
            objects = [objects[i] for i in pick]
        names = ", ".join(str(d) for d in args.data)
        sections.append(("dataset", f"{names} split {args.split} ({len(objects)} objects)", objects))
    if args.object:
        try:
            objects = file_objects(args.object, cache, args.views, args.seed, args.camera)
        except (FileNotFoundError, ValueError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        sections.append(("objects", ", ".join(Path(s).name for s in args.object), objects))
    for key, desc, objects in sections:
        results = evaluate(planners, objects, config)
        out = args.out / key if len(sections) > 1 else args.out
        title = (args.title + " — " if args.title else "") + desc
        paths = write_report(results, out, title,
                             data={"description": desc, "split": args.split if key == "dataset" else None,
                                   "camera": args.camera.name if args.camera is not None else None})
        print(markdown_table(results, title))
        print(f"wrote {paths['json']}, {paths['table']}, {paths['plot']}")
    return 0
