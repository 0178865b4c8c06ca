"""``gpnet data ...``: objects, generate, inspect, verify (see gpnet_ros.data.generate)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(sub) -> None:
    data = sub.add_parser("data", help="synthetic grasp dataset: objects, generation, inspection")
    dsub = data.add_subparsers(dest="data_command", required=True)

    p = dsub.add_parser("objects", help="write procedural objects (8 categories and the shape families), "
                                        "import pybullet_data's random_urdfs, or convert mesh/URDF files")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--per-category", type=int, default=20, help="objects per category")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--categories", nargs="*", default=None, help="subset of the 8 categories")
    p.add_argument("--per-family", type=int, default=0,
                   help="also this many objects of each shape family (superquadric, primitive_union, extrusion, "
                        "revolved, handled, ring, plate, stick)")
    p.add_argument("--random-urdfs", metavar="RANGE", default=None,
                   help="also import pybullet_data's random_urdfs in this index range, e.g. 0-399 (000-299 train, "
                        "300-399 validation; 400-999 are reserved for independent evaluation and refused)")
    p.add_argument("--from-file", type=Path, action="append", default=[],
                   help="also convert this mesh (.obj/.stl/.ply) or URDF into an object (repeatable)")
    p.set_defaults(func=_objects)

    p = dsub.add_parser("generate", help="settle, sample, score, trial and render every object")
    p.add_argument("--objects", type=Path, required=True, help="folder of object .json files")
    p.add_argument("--out", type=Path, required=True, help="dataset folder (resumes if it exists)")
    p.add_argument("--grasps-per-object", type=int, default=2000)
    p.add_argument("--views", type=int, default=0,
                   help="depth views stored per object (default 0: training renders its views online)")
    p.add_argument("--pitch-per-pair", type=int, default=4)
    p.add_argument("--depth-noise", type=float, default=0.0, help="depth noise std, metres")
    p.add_argument("--test-fraction", type=float, default=0.2, help="test share of each procedural category")
    p.add_argument("--val-fraction", type=float, default=0.1, help="validation share of each procedural category")
    p.add_argument("--max-depth", type=float, default=0.016,
                   help="deepest grasp-depth back-off tried before a candidate counts as colliding, metres")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2, help="parallel processes")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run on a Ray cluster instead (HOST:PORT of its head, or 'auto'); every node must see "
                        "--objects and --out at the same paths")
    p.set_defaults(func=_generate)

    p = dsub.add_parser("inspect", help="draw an object's grasps and one view; print label shares")
    p.add_argument("file", type=Path, help="a dataset .npz (grasps/<name>.npz)")
    p.add_argument("--png", type=Path, default=None, help="write the picture here")
    p.add_argument("--num-grasps", type=int, default=30, help="grasps of each kind drawn")
    p.add_argument("--view", type=int, default=0)
    p.set_defaults(func=_inspect)

    p = dsub.add_parser("verify", help="check every file of a dataset or a committed label set (labels/...) "
                                       "against its manifest checksums")
    p.add_argument("root", type=Path)
    p.set_defaults(func=_verify)

    p = dsub.add_parser("labels", help="build, label and pack a label set from its recipe (config/labels_*.yaml): "
                                       "objects, then `generate` without views, then labels/<set>/ (resumable)")
    p.add_argument("recipe", type=Path, nargs="?", default=None,
                   help="the label set's recipe, e.g. config/labels_v2.yaml (or --files)")
    p.add_argument("--files", type=Path, nargs="+", default=None,
                   help="instead of a recipe: your own meshes / URDFs (files, or folders of them), labelled as "
                        "dataset v2 (200 grasps each, 20%% validation, 20%% test)")
    p.add_argument("--work", type=Path, required=True, help="folder for the objects and generated shards")
    p.add_argument("--out", type=Path, required=True, help="the label set folder to write, e.g. labels/gpnet_v2")
    p.add_argument("--workers", type=int, default=2, help="parallel processes")
    p.set_defaults(func=_labels)

    p = dsub.add_parser("rebuild", help="build a label set's objects from their recipes and check their checksums")
    p.add_argument("labels", type=Path, help="the label set folder, e.g. labels/gpnet_v2")
    p.add_argument("--out", type=Path, required=True, help="objects go to OUT/<shard>/")
    p.set_defaults(func=_rebuild)


def _objects(args: argparse.Namespace) -> int:
    from gpnet_ros.objects.build import build_objects

    try:  # refused before anything is written
        models = build_objects(args.out, args.per_category, args.seed, args.categories, args.per_family,
                               args.random_urdfs or "", args.from_file, progress=True)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {len(models)} objects to {args.out}")
    return 0


def _generate(args: argparse.Namespace) -> int:
    from gpnet_ros.data.generate import GenerateConfig, generate_dataset
    from gpnet_ros.data.storage import DatasetError

    config = GenerateConfig(grasps_per_object=args.grasps_per_object, views=args.views,
                            pitch_per_pair=args.pitch_per_pair, depth_noise_std=args.depth_noise,
                            test_fraction=args.test_fraction, val_fraction=args.val_fraction,
                            max_depth=args.max_depth, seed=args.seed)
    try:
        manifest = generate_dataset(args.objects, args.out, config, workers=args.workers, ray_address=args.ray)
    except (DatasetError, FileNotFoundError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    c = manifest["counts"]
    print(f"dataset {args.out}: {c['objects']} objects ({c['train']} train / {c['test']} test), "
          f"{c['grasps']} grasps, {c['views']} views; manifest id {manifest['manifest_id']}")
    print("label shares: " + ", ".join(f"{k} {v:.3f}" for k, v in manifest["label_shares"].items()))
    return 0


def _inspect(args: argparse.Namespace) -> int:
    from gpnet_ros.data.inspect import describe_record, draw_record
    from gpnet_ros.data.storage import DatasetError, read_record

    try:
        rec = read_record(args.file)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(describe_record(rec))
    if args.png:
        draw_record(rec, args.png, num_grasps=args.num_grasps, view=args.view)
        print(f"wrote {args.png}")
    return 0


def _verify(args: argparse.Namespace) -> int:
    from gpnet_ros.data.labels import is_label_set, verify_labels
    from gpnet_ros.data.storage import DatasetError, verify_dataset

    try:
        problems = verify_labels(args.root) if is_label_set(args.root) else verify_dataset(args.root)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for line in problems:
        print(line)
    print("OK" if not problems else f"{len(problems)} problem(s)")
    return 0 if not problems else 1


def _labels(args: argparse.Namespace) -> int:
    from gpnet_ros.data.label_recipe import make_label_set, own_objects_recipe, read_recipe
    from gpnet_ros.data.storage import DatasetError

    if (args.recipe is None) == (args.files is None):
        print("error: give a recipe or --files, not both", file=sys.stderr)
        return 2
    try:
        recipe = read_recipe(args.recipe) if args.recipe else own_objects_recipe(args.files, args.out.name)
        manifest = make_label_set(recipe, args.work, args.out, workers=args.workers)
    except (DatasetError, ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    c = manifest["counts"]
    print(f"label set {args.out}: {c['objects']} objects ({c['train']} train / {c['val']} val / {c['test']} test), "
          f"{c['grasps']} grasps; manifest id {manifest['manifest_id']}")
    return 0


def _rebuild(args: argparse.Namespace) -> int:
    from gpnet_ros.data.labels import read_label_manifest, rebuild_objects
    from gpnet_ros.data.storage import DatasetError

    try:
        manifest = read_label_manifest(args.labels)
        for s in manifest["shards"]:
            name = s["recipe"]["name"]
            rebuild_objects(args.labels, name, args.out / name, manifest, progress=True)
            print(f"{name}: {len(s['objects'])} objects rebuilt in {args.out / name}, checksums match")
    except (DatasetError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
