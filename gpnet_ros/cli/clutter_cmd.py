"""``gpnet clutter``: clutter removal in one process, without ROS (gpnet_ros.eval.clutter_protocol),
planners side by side on the same rounds (same objects, same seeds)."""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

#: Seeds of the procedural objects of round r: ROUND_SEED_BASE + 100 r + i, far from any dataset's
#: (datasets use seed * 1000 + i with small seeds).
ROUND_SEED_BASE = 7_000_000


def add_parser(sub) -> None:
    from gpnet_ros.cli.protocol_cmd import _positive_int

    p = sub.add_parser("clutter", help="clutter removal in one process, without ROS: piles or packed rows of "
                                       "procedural objects, grasp success and declutter rates")
    p.add_argument("--scene", choices=("pile", "packed"), default="pile", help="layout of each round")
    p.add_argument("--objects", type=_positive_int, default=5, help="objects per round")
    p.add_argument("--rounds", type=_positive_int, default=20, help="rounds per planner")
    p.add_argument("--planner", action="append", default=None,
                   help="planner (repeatable; default: gpnet and antipodal)")
    p.add_argument("--seed", type=int, default=0, help="seed of the rounds (objects and layouts)")
    p.add_argument("--model", type=Path, default=None, help="GPNet checkpoint (default: the shipped model)")
    p.add_argument("--out", type=Path, default=Path("out/clutter"), help="where results.json and results.md go")
    p.set_defaults(func=_run)


def round_objects(round_index: int, n: int, seed: int) -> list[tuple[str, int]]:
    """(category, object seed) of the ``n`` objects of a round: categories drawn (seeded) from
    the procedural categories, object seeds unseen by any dataset."""
    import numpy as np

    from gpnet_ros.objects.model import CATEGORIES

    rng = np.random.default_rng([seed, round_index])
    cats = rng.choice(sorted(CATEGORIES), size=n, replace=True)
    return [(str(c), ROUND_SEED_BASE + 100_000 * (seed % 10) + 100 * round_index + i) for i, c in enumerate(cats)]


def _run(args: argparse.Namespace) -> int:
    from gpnet_ros.cli.protocol_cmd import planner_factories
    from gpnet_ros.core.atomic_io import atomic_write_text
    from gpnet_ros.core.progress import Progress
    from gpnet_ros.eval.clutter_protocol import run_round, summarize
    from gpnet_ros.objects.procedural import generate_object
    from gpnet_ros.sim.robot_world import RobotCell

    planners = planner_factories(args, "clutter")
    if planners is None:
        return 2
    factories, names = planners
    cache = Path(tempfile.mkdtemp(prefix="gpnet_clutter_"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    for name in names:
        planner = factories[name]()
        rounds = []
        bar = Progress(total=args.rounds, desc=f"clutter {name}", unit="round")
        for r in range(args.rounds):
            models = [generate_object(c, s, cache) for c, s in round_objects(r, args.objects, args.seed)]
            cell = RobotCell(cache_dir=cache)   # a fresh cell per round: rounds do not depend on each other
            try:
                def line(rec, a, name=name, bar=bar):
                    bar.write(f"  {name}: round {rec.round + 1} attempt {a.attempt + 1}: "
                              + (f"SUCCESS, removed {a.removed}" if a.success else f"FAIL ({a.reason})")
                              + f", {a.objects_seen} objects seen, planning {a.planning_s * 1e3:.0f} ms")

                rec = run_round(cell, models, planner, r, args.seed * 1000 + r, args.scene, on_attempt=line)
            finally:
                cell.close()
            rounds.append(rec)
            bar.write(f"  {name}: round {r + 1}: removed {rec.removed}/{len(rec.placed)} in {len(rec.attempts)} "
                      f"attempts; ended: {rec.end}")
            bar.update(1)
        bar.close()
        results[name] = {"summary": summarize(rounds), "rounds": [x.to_dict() for x in rounds]}
        atomic_write_text(out / "results.json", json.dumps({"scene": args.scene, "objects": args.objects,
                                                            "planners": results}, indent=1))
    table = markdown(results, args.scene, args.objects)
    atomic_write_text(out / "results.md", table)
    print("\n" + table)
    return 0


def markdown(results: dict[str, dict], scene: str, objects: int) -> str:
    """The planners side by side: grasp success rate and declutter rate, with their counts."""
    lines = [f"# Clutter removal in simulation: {scene} of {objects} objects\n",
             "| planner | rounds | grasp success | declutter |", "|---|---|---|---|"]
    for name, r in results.items():
        s = r["summary"]
        lines.append(f"| {name} | {s['rounds']} | {100 * s['grasp_success_rate']:.1f}% ({s['successes']}/"
                     f"{s['attempts']}) | {100 * s['declutter_rate']:.1f}% ({s['removed']}/{s['placed']}) |")
    return "\n".join(lines) + "\n"
