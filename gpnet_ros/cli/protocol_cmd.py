"""``gpnet protocol``: the lift protocol in one process, without ROS (the in-process twin of
``gpnet demo``: same cell, segmentation, planners, executor, objects and seeds; no DDS and no
real-time pacing, so several times faster per trial, docs/DESIGN_NOTES.md). For many trials per object."""
from __future__ import annotations

import argparse
import tempfile
from contextlib import ExitStack
from pathlib import Path


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def add_protocol_arguments(p, out_default: Path) -> None:
    """The options gpnet demo and gpnet protocol share: objects, trials, planners, seed, out."""
    p.add_argument("--object", action="append", default=None, metavar="SPEC",
                   help="object to test (repeatable): a mesh/URDF path, 'category:seed' or 'pybullet_data/<path>' "
                        "(default: six procedural test objects, pybullet_data's mug and duck)")
    p.add_argument("--trials", type=_positive_int, default=3, help="trials per object (paper: 3)")
    p.add_argument("--planner", action="append", default=None,
                   help="planner to run the protocol with (repeatable; default: gpnet and antipodal)")
    p.add_argument("--seed", type=int, default=0, help="seed of the resting poses (trial t of object i: "
                                                       "seed*1000 + 10*i + t)")
    p.add_argument("--out", type=Path, default=out_default, help="where results.json, results.md and PNGs go")
    add_camera_arguments(p)


def camera_argument(text: str):
    """argparse type of ``--camera``: a camera model preset (gpnet_ros.sim.depth_camera)."""
    from gpnet_ros.sim.depth_camera import camera_model

    try:
        return camera_model(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _hand_eye(text: str):
    from gpnet_ros.sim.depth_camera import HandEyeError

    try:
        return HandEyeError.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_camera_arguments(p, calibrate_flag: bool = True) -> None:
    """``--camera NAME``, ``--extrinsic-error M,DEG`` and ``--no-level-table``: the simulated
    cell's depth sensor and hand-eye error (gpnet_ros.sim.depth_camera; docs/CAMERAS.md) and the
    per-cloud correction; ``calibrate_flag``: also ``--calibrate`` / ``--no-calibrate``."""
    p.add_argument("--camera", type=camera_argument, default=None, metavar="NAME",
                   help="the depth sensor: ideal (default: the cell's camera, 1 mm Gaussian noise), d435, d415, d455 "
                        "(RealSense active stereo: z^2 noise, stereo shadow, edges, holes, scale bias) or dex "
                        "(VGN/GIGA's training noise); NAME@WxH for another resolution (d435@424x240)")
    p.add_argument("--extrinsic-error", type=_hand_eye, default=None, metavar="M,DEG",
                   help="a hand-eye calibration error: the camera really sits M metres and DEG degrees off the pose "
                        "the robot is told (random axes, seeded), e.g. 0.01,1")
    p.add_argument("--no-level-table", dest="level_table", action="store_false",
                   help="do not correct each cloud's camera tilt and height from the level table (default: corrected; "
                        "gpnet_ros.calibration.plane_correction)")
    if calibrate_flag:
        p.add_argument("--calibrate", action=argparse.BooleanOptionalAction, default=None,
                       help="run the markerless hand-eye calibration once at the start (as gpnet calibrate) and plan "
                            "with its result (default: on with --extrinsic-error, off without)")


def wants_calibration(args: argparse.Namespace) -> bool:
    """``--calibrate`` as given, else on exactly when a hand-eye error is set."""
    if getattr(args, "calibrate", None) is not None:
        return bool(args.calibrate)
    error = getattr(args, "extrinsic_error", None)
    return error is not None and not error.is_zero


def calibrate_if_asked(args: argparse.Namespace, cell, command: str):
    """Calibrate ``cell``'s camera when :func:`wants_calibration`; its belief replaced by the
    result (kept as it was, with the reason printed, when refused). Returns the run or None."""
    if not wants_calibration(args):
        return None
    from gpnet_ros.eval.cell_calibration import calibrate_cell

    run = calibrate_cell(cell, seed=int(getattr(args, "seed", 0)))
    cell.camera_belief = run.belief(cell.camera_belief)
    print(f"gpnet {command}: {run.result.describe()}"
          + ("" if run.result.ok else "; planning with the configured pose"))
    return run


def camera_description(args: argparse.Namespace) -> str:
    """The camera options of ``args`` in words, for report titles."""
    camera = getattr(args, "camera", None)
    error = getattr(args, "extrinsic_error", None)
    words = f"camera {camera.name if camera is not None else 'ideal'}"
    if error is not None and not error.is_zero:
        words += f", hand-eye error {1000 * error.translation:g} mm / {error.rotation_deg:g} deg"
    words += "" if getattr(args, "level_table", True) else ", no level-table correction"
    asked = getattr(args, "calibrate", False) is not False     # a command with the flag
    return words + (", hand-eye calibrated" if asked and wants_calibration(args) else "")


def add_cell_arguments(p) -> None:
    """``--pad-torsion``, ``--coupled-fingers`` and ``--position-squeeze``: the cell's gripper as
    configured (gpnet protocol, gpnet clutter)."""
    p.add_argument("--pad-torsion", action="store_true",
                   help="give the cell's finger pads the torsional friction of a soft pad's contact patch "
                        "(sim.robot_world.pad_spinning_friction(), 3.86 mm; default 0, as the label trial's pads)")
    p.add_argument("--coupled-fingers", action="store_true",
                   help="couple the cell's fingers as the 2F-85's linkage does (both always equally far from the "
                        "centre; default: independent fingers, as the label trial's)")
    p.add_argument("--position-squeeze", action="store_true",
                   help="keep squeezing with the capped position motor after the fingers stall (the cell before "
                        "2026-12-22; default: the exact grip force by torque, as the label trial squeezes)")


def cell_config(args: argparse.Namespace):
    """The RobotCell configuration ``args`` ask for (``--camera``, ``--extrinsic-error``,
    ``--pad-torsion``, ``--coupled-fingers``, ``--position-squeeze``)."""
    from dataclasses import replace

    from gpnet_ros.sim.robot_world import CellConfig, pad_spinning_friction

    config = CellConfig()
    if getattr(args, "camera", None) is not None:
        config = replace(config, camera_model=args.camera)
    if getattr(args, "extrinsic_error", None) is not None:
        config = replace(config, hand_eye_error=args.extrinsic_error)
    if getattr(args, "pad_torsion", False):
        config = replace(config, pad_spinning_friction=pad_spinning_friction())
    if getattr(args, "coupled_fingers", False):
        config = replace(config, coupled_fingers=True)
    if getattr(args, "position_squeeze", False):
        config = replace(config, torque_squeeze=False)
    return config


def planner_factories(args: argparse.Namespace, command: str) -> tuple[dict, list[str]] | None:
    """(the planner factories with ``args.model``, the names ``args.planner`` asks for (default
    gpnet and antipodal)); None, after a line saying which, when a name is unknown."""
    from gpnet_ros.planning.registry import available_planners

    factories = available_planners(str(args.model) if args.model else None)
    names = args.planner or ["gpnet", "antipodal"]
    unknown = [n for n in names if n not in factories]
    if unknown:
        print(f"gpnet {command}: unknown planner(s) {unknown}; one of {sorted(factories)}")
        return None
    return factories, names


def add_parser(sub) -> None:
    p = sub.add_parser("protocol", help="the lift protocol in one process, without ROS (fast; many trials)")
    add_protocol_arguments(p, Path("out/protocol"))
    p.add_argument("--model", type=Path, default=None, help="GPNet checkpoint (default: the shipped model)")
    p.add_argument("--retries", type=int, default=2,
                   help="after a miss found before the lift (the fingers closed on nothing), plan from a fresh cloud "
                        "and try again up to this many times; the table stays first-attempt success (default 2)")
    p.add_argument("--label-replay", action="store_true",
                   help="replay every executed grasp in the label trial (gpnet eval's free gripper) on the same "
                        "rest pose, and report how often the two agree")
    add_cell_arguments(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    with tempfile.TemporaryDirectory(prefix="gpnet_protocol_") as cache:   # the trials' objects and URDFs
        return _run_in(args, Path(cache))


def _run_in(args: argparse.Namespace, cache: Path) -> int:

    from gpnet_ros.core.progress import Progress
    from gpnet_ros.eval.grasp_protocol import CellTrials, replay_in_label_trial
    from gpnet_ros.eval.protocol_objects import DEFAULT_OBJECTS
    from gpnet_ros.eval.protocol_report import markdown_table, write_report
    from gpnet_ros.eval.trial_core import run_protocol
    from gpnet_ros.objects.loaders import load_object_spec, parse_object_spec
    from gpnet_ros.sim.robot_world import RobotCell
    from gpnet_ros.sim.world import TrialWorld

    specs = args.object or DEFAULT_OBJECTS
    planners = planner_factories(args, "protocol")
    if planners is None:
        return 2
    factories, names = planners
    models = []
    for spec in specs:
        try:
            models.append(load_object_spec(*parse_object_spec(spec), cache / "objects"))
        except (OSError, ValueError) as exc:
            print(f"gpnet protocol: object '{spec}': {exc}")
            return 2
    results: dict[str, list[dict]] = {}
    config = cell_config(args)
    with RobotCell(config, cache_dir=cache) as cell, ExitStack() as stack:
        calibration = calibrate_if_asked(args, cell, "protocol")
        label_world = None
        if args.label_replay:   # the label trial's world, beside the cell's
            label_world = stack.enter_context(TrialWorld(cell.config.gripper, cache_dir=cache,
                                                         pad_friction=cell.config.pad_friction))
        for name in names:
            trials = CellTrials(cell, models, factories[name](), level=args.level_table)
            bar = Progress(total=len(models) * args.trials, desc=name, unit="trial")

            def done(rec, records, name=name, bar=bar, trials=trials):
                if label_world is not None:
                    replay_in_label_trial(trials, rec, label_world)
                cloud = rec.picture.get("cloud_camera")
                if cloud is not None:
                    rec.picture["cloud_camera"] = cloud[:: max(1, len(cloud) // 20000)]   # for the PNG only
                bar.write(f"  {name}: {rec.object} trial {rec.trial + 1}/{args.trials}: "
                          f"{'SUCCESS' if rec.success else 'FAIL'}{'' if rec.success else f' ({rec.reason})'}, "
                          f"planning {rec.planning_s * 1e3:.0f} ms"
                          + (f", label trial {rec.label_trial}" if rec.label_trial else "")
                          + (f", {rec.attempts - 1} retries: {'SUCCESS' if rec.retry_success else 'FAIL'}"
                             if rec.attempts > 1 else ""))
                bar.set_postfix(success=f"{sum(r.success for r in records)}/{len(records)}")
                bar.update(1)

            records = run_protocol(trials, len(models), args.trials, args.seed, retries=max(args.retries, 0),
                                   on_record=done)
            results[name] = [r.report_row() for r in records]
            bar.close()
    spin = config.pad_spinning_friction
    torsion = (f", pads' torsional friction {spin * 1e3:.2f} mm" if spin else "") \
        + (", coupled fingers" if config.coupled_fingers else "") \
        + ("" if config.torque_squeeze else ", position-motor squeeze")
    write_report(results, args.out, f"Lift protocol in simulation, in one process (gpnet protocol, "
                                    f"{camera_description(args)}{torsion})",
                 calibration=calibration.result.describe() if calibration is not None else "")
    print(markdown_table(results))
    print(f"results: {args.out / 'results.md'}, {args.out / 'results.json'}")
    return 0
