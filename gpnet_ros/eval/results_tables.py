"""The results tables of docs/RESULTS.md and the README's headline table, written from the
results.json of the run folders under docs/results/, so that a table cannot drift from its run.

    python -m gpnet_ros.eval.results_tables           # rewrite the tables in place
    python -m gpnet_ros.eval.results_tables --check   # exit 1 when a file differs from what it would write

A table sits between ``<!-- table:NAME begin -->`` and ``<!-- table:NAME end -->`` lines; only
the lines between the markers are rewritten, the prose around them is the author's. Every
table of ``TABLES`` must appear in one of ``FILES``, and every marker must name one of them.
The run folders (relative to docs/results/) are the constants below, and RESULTS.md's tables
name them; a new run of a kind means: commit its folder, point the constant at it, rerun this
command (the README's headline table reads the same runs).

The JSON it reads is what the commands write:
- the lift protocol (``gpnet protocol``, ``gpnet demo``; ``protocol_report.write_results_json``):
  ``summary`` per planner with successes, trials, retry_successes and failure_reasons;
- clutter removal (``gpnet clutter``; ``clutter_report.write_summaries``): ``planners`` ->
  ``summary`` with successes, attempts, removed and placed;
- the evaluation harness (``gpnet eval``): ``planners`` -> ``overall`` -> ``sim_success``.

Plain JSON and the standard library: no ROS, no simulator.
"""
from __future__ import annotations

import argparse
import difflib
import json
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from gpnet_ros.core.atomic_io import atomic_write_text

ROOT = Path(__file__).resolve().parents[2]
#: where the run folders are, relative to the repository root
RUNS = Path("docs") / "results"
#: the files whose tables this module writes, relative to the repository root
FILES = (Path("docs") / "RESULTS.md", Path("README.md"))
#: a marker is a line of its own (one quoted inside a line of prose is no marker)
_BLOCK = re.compile(r"^(<!-- table:(\w+) begin -->\n)(.*?)^(<!-- table:(\w+) end -->)$", re.S | re.M)
_ANY_MARKER = re.compile(r"^<!-- table:(\w+) (begin|end) -->$", re.M)

#: the current runs of each kind (folders under docs/results/)
PROTOCOL_EVEN, PROTOCOL_ODD = "v4/protocol_even", "v4/protocol_odd"
PROTOCOL6 = ("v4/protocol6_even", "v4/protocol6_odd")
CLUTTER = {0: "v4/clutter_s0", 7: "v4/clutter_s7", 3: "v4/clutter_s3"}
ROS10_EVEN, ROS10_ODD = "v4/seeded/demo_ros10_even", "v4/seeded/demo_ros10_odd"
ROS30 = ("v4/seeded/demo_ros30_even", "v4/seeded/demo_ros30_odd")
#: the shipped model, the one before it (the same weights without the contact head), and the model
#: the older runs measured (the same weights at 256 random contacts; models/README.md): tables
#: name the model of each GPNet figure
SHIPPED, V21, V2 = "v2.2", "v2.1", "v2"
#: the camera runs (scripts/eval_cameras.sh): (the camera and what the pipeline does, folder, model)
CAMERAS = (
    ("`ideal` (the cell's camera before the presets)", "v9/cameras/ideal", SHIPPED),
    ("`ideal` (the cell's camera before the presets)", "v7/cameras/ideal", V21),
    ("`ideal` (the cell's camera before the presets)", "v6/cameras/ideal", V2),
    ("`d435`", "v6/cameras/d435", V2),
    ("`d435` + 3 mm / 0.5 deg, calibrated", "v6/cameras/d435_3mm_05deg", V2),
    ("`d435` + 10 mm / 1 deg, calibrated", "v9/cameras/d435_10mm_1deg", SHIPPED),
    ("`d435` + 10 mm / 1 deg, calibrated", "v7/cameras/d435_10mm_1deg", V21),
    ("`d435` + 10 mm / 1 deg, calibrated", "v6/cameras/d435_10mm_1deg", V2),
    ("`d435`, calibrated (no hand-eye error; the calibration's depth scale)", "v6/cameras/d435_calibrated", V2),
    ("`dex`", "v9/cameras/dex", SHIPPED),
    ("`dex`", "v7/cameras/dex", V21),
    ("`dex`", "v6/cameras/dex", V2),
    ("`d435`, no level-table correction", "v6/cameras/d435_uncorrected", V2),
    ("`d435` + 3 mm / 0.5 deg, level table only", "v6/cameras/d435_3mm_05deg_level_only", V2),
    ("`d435` + 10 mm / 1 deg, level table only", "v6/cameras/d435_10mm_1deg_level_only", V2),
    ("`d435` + 10 mm / 1 deg, no correction", "v6/cameras/d435_10mm_1deg_uncorrected", V2),
    ("`dex`, no level-table correction", "v6/cameras/dex_uncorrected", V2),
)
#: clutter and the ROS demo under d435 + 10 mm / 1 deg: (folder, model), newest first
CAMERA_CLUTTER = (("v9/cameras/clutter_d435_10mm_1deg", SHIPPED), ("v7/cameras/clutter_d435_10mm_1deg", V21),
                  ("v6/cameras/clutter_d435_10mm_1deg", V2))
CAMERA_DEMO = (("v9/cameras/demo_d435_10mm_1deg", SHIPPED), ("v7/cameras/demo_d435_10mm_1deg", V21),
               ("v6/cameras/demo_d435_10mm_1deg", V2))
CAMERA_HEADLINE = ("v9/cameras/d435_10mm_1deg", SHIPPED)
#: `make demo`: (folder, model)
MAKE_DEMO = ("v9/make_demo", SHIPPED)
#: evaluation sets: (label, folder, name of the model in that run, model, the folder of antipodal's
#: run of the same views: a new model is evaluated alone and paired with the baseline's run)
_VAL_REAL = "validation real shapes: random_urdfs 300-399, 60 objects x 4 views"
_NAMED = "pybullet_data's 8 named objects x 4 views"
_TEST = "the procedural test split: 240 objects of 16 categories x 4 views"
_TEST3 = "the test split of shape version 3 (labels/gpnet_v4_categories): 64 objects of 8 categories x 4 views"
EVAL_SETS = tuple((label, f"v{v}/{folder}", name, model, f"v8/{folder}")
                  for label, folder in ((_VAL_REAL, "val_real"), (_NAMED, "named"), (_TEST, "test_proc"),
                                        (_TEST3, "test_v4cat"))
                  for v, name, model in ((9, "gpnet", SHIPPED), (8, "gpnet", V21), (8, "gpnet_v2", V2)))
NO_GRASPS = "the planner returned no grasps"


class Runs:
    """The results.json files under ``root/docs/results``, each read once."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self._docs: dict[str, dict] = {}

    def has(self, folder: str) -> bool:
        """Whether the run folder ``folder`` has a results.json."""
        return (self.root / RUNS / folder / "results.json").exists()

    def doc(self, folder: str) -> dict:
        if folder not in self._docs:
            self._docs[folder] = json.loads((self.root / RUNS / folder / "results.json").read_text())
        return self._docs[folder]

    def protocol(self, folders: Sequence[str], planner: str) -> dict | None:
        """Successes, trials, retry_successes and failure reasons of ``planner`` summed over the
        protocol runs ``folders``; None when one of them did not run that planner."""
        total: dict = {"successes": 0, "trials": 0, "retry_successes": 0, "reasons": {}}
        for folder in folders:
            s = self.doc(folder)["summary"].get(planner)
            if s is None:
                return None
            for key in ("successes", "trials"):
                total[key] += s[key]
            total["retry_successes"] += s.get("retry_successes", s["successes"])
            for reason, n in s["failure_reasons"].items():
                total["reasons"][reason_name(reason)] = total["reasons"].get(reason_name(reason), 0) + n
        return total

    def clutter(self, folders: Sequence[str], planner: str) -> dict:
        """Successes, attempts, removed and placed of ``planner`` summed over clutter runs."""
        keys = ("successes", "attempts", "removed", "placed")
        sums = [self.doc(f)["planners"][planner]["summary"] for f in folders]
        return {k: sum(s[k] for s in sums) for k in keys}

    def sim_success(self, folder: str, planner: str, k: str = "10") -> float:
        return float(self.doc(folder)["planners"][planner]["overall"]["sim_success"][k])


def reason_name(key: str) -> str:
    """A failure reason of a summary, the same whichever path wrote it (in process the planner's
    reason is 'planner: ...', over ROS 'planner returned no grasps')."""
    if key in ("planner", "planner returned no grasps"):
        return NO_GRASPS
    if key.startswith("gripper closed to"):
        return "the gripper closed on nothing (a miss before the lift)"
    if key in ("grasp", "return"):
        return f"tracking error during the {key}"
    return re.sub(r" \(\d+ tried\)$", "", key)


def rate(k: int, n: int) -> str:
    return f"{100 * k / n:.1f}% ({k}/{n})" if n else "–"


def _cells(*values: str) -> list[str]:
    """Bold the highest rate (or score) of a row's planner cells; '–' and ties stay plain."""
    nums = [float(v.split("%")[0]) if v not in ("–", "") else None for v in values]
    top = max((x for x in nums if x is not None), default=None)
    if top is None or sum(x == top for x in nums) > 1 or sum(x is not None for x in nums) < 2:
        return list(values)
    return [f"**{v}**" if x == top else v for v, x in zip(values, nums, strict=True)]


def _table(header: Sequence[str], rows: list[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in rows]


def _where(*folders: str) -> str:
    return ", ".join(f"`{f}/`" for f in folders)


def _protocol_rate(runs: Runs, folders: Sequence[str], planner: str, retries: bool = False) -> str:
    s = runs.protocol(folders, planner)
    return "–" if s is None else rate(s["retry_successes" if retries else "successes"], s["trials"])


def protocol_table(runs: Runs) -> list[str]:
    both = (PROTOCOL_EVEN, PROTOCOL_ODD)
    rows = []
    for label, folders in (("random_urdfs 300-358 even (30 objects) x 3", (PROTOCOL_EVEN,)),
                           ("random_urdfs 301-359 odd (30 objects) x 3", (PROTOCOL_ODD,)),
                           ("all 60 validation objects x 3", both)):
        cells = _cells(_protocol_rate(runs, folders, "gpnet"), _protocol_rate(runs, folders, "antipodal"))
        rows.append([label, *cells, _where(*folders) if len(folders) == 1 else ""])
    g, a = runs.protocol(both, "gpnet"), runs.protocol(both, "antipodal")
    rows.append([f"trials where {NO_GRASPS}, 60 x 3", rate(g["reasons"].get(NO_GRASPS, 0), g["trials"]),
                 rate(a["reasons"].get(NO_GRASPS, 0), a["trials"]), ""])
    rows.append(["all 60 x 6 (`--trials 6 --planner gpnet`)", _protocol_rate(runs, PROTOCOL6, "gpnet"), "–",
                 _where(*PROTOCOL6)])
    rows.append(["the same, with retries after a miss before the lift",
                 _protocol_rate(runs, PROTOCOL6, "gpnet", retries=True), "–", ""])
    return _table(("objects", "gpnet (v2)", "antipodal", "run folder"), rows)


def failures_table(runs: Runs) -> list[str]:
    columns = (("gpnet, 60 x 3", (PROTOCOL_EVEN, PROTOCOL_ODD), "gpnet"),
               ("antipodal, 60 x 3", (PROTOCOL_EVEN, PROTOCOL_ODD), "antipodal"),
               ("gpnet, 60 x 6", PROTOCOL6, "gpnet"))
    counts = [runs.protocol(folders, planner)["reasons"] for _, folders, planner in columns]
    reasons = sorted({r for c in counts for r in c}, key=lambda r: (-sum(c.get(r, 0) for c in counts), r))
    rows = [[r, *(str(c.get(r, 0)) for c in counts)] for r in reasons]
    rows.append(["**all failures**", *(f"**{sum(c.values())}**" for c in counts)])
    return _table(("failure", *(name for name, _, _ in columns)), rows)


def agreement_table(runs: Runs) -> list[str]:
    """The executed grasps replayed in the label trial (``--label-replay``): does the cell hold
    exactly when the label trial says SUCCESS? COLLISION is a geometric check before any physics."""
    rows = []
    for planner in ("gpnet", "antipodal"):
        trials = [r for f in (PROTOCOL_EVEN, PROTOCOL_ODD) for r in runs.doc(f)["trials"][planner]]
        recs = [r for r in trials if r.get("label_trial")]
        agree = [r for r in recs if (r["label_trial"] == "SUCCESS") == bool(r["success"])]
        physics = [r for r in recs if r["label_trial"] != "COLLISION"]
        lost = [r for r in recs if not r["success"]]
        rows.append([planner, str(len(recs)), f"{sum(r['label_trial'] == 'SUCCESS' for r in lost)} of {len(lost)}",
                     rate(len(agree), len(recs)), rate(sum(r in agree for r in physics), len(physics))])
    return _table(("planner, 60 x 3", "grasps replayed", "cell failures the label trial calls SUCCESS", "agree",
                   "agree, COLLISION left out"), rows)


def clutter_table(runs: Runs) -> list[str]:
    rows = []
    sets = [(f"`--seed {seed}`", (folder,)) for seed, folder in CLUTTER.items()]
    for label, folders in sets + [("three seeds", tuple(CLUTTER.values()))]:
        g, a = runs.clutter(folders, "gpnet"), runs.clutter(folders, "antipodal")
        grasp = _cells(rate(g["successes"], g["attempts"]), rate(a["successes"], a["attempts"]))
        cleared = _cells(rate(g["removed"], g["placed"]), rate(a["removed"], a["placed"]))
        rows.append([label, grasp[0], cleared[0], grasp[1], cleared[1], _where(*folders) if len(folders) == 1 else ""])
    return _table(("rounds", "gpnet: grasp success", "gpnet: cleared", "antipodal: grasp success",
                   "antipodal: cleared", "run folder"), rows)


def ros_table(runs: Runs) -> list[str]:
    rows = []
    for label, folders, where in (("random_urdfs 300-318 even (10 objects) x 3", (ROS10_EVEN,), True),
                                  ("random_urdfs 301-319 odd (10 objects) x 3", (ROS10_ODD,), True),
                                  ("both, 20 objects x 3", (ROS10_EVEN, ROS10_ODD), False),
                                  ("all 60 validation objects x 3 (`--planner gpnet`)", ROS30, True)):
        cells = _cells(_protocol_rate(runs, folders, "gpnet"), _protocol_rate(runs, folders, "antipodal"))
        rows.append([label, *cells, _where(*folders) if where else ""])
    return _table(("objects", "gpnet (v2)", "antipodal", "run folder"), rows)


def make_demo_table(runs: Runs) -> list[str]:
    folder, _ = MAKE_DEMO
    summary = runs.doc(folder)["summary"]
    planners = list(summary)
    objects = list(dict.fromkeys(o for p in planners for o in summary[p]["per_object"]))
    rows = []
    for o in objects:
        got = [summary[p]["per_object"].get(o) for p in planners]
        rows.append([o, *(f"{s['success']}/{s['trials']}" if s else "–" for s in got)])
    rows.append([f"**all** (`{folder}/`)", *_cells(*(rate(summary[p]["successes"], summary[p]["trials"])
                                                        for p in planners))])
    return _table(("object", *planners), rows)


def camera_table(runs: Runs) -> list[str]:
    """The lift protocol under each camera model (30 validation objects x 3), then clutter and
    the ROS demo under d435 + 10 mm / 1 deg; one row per run, with the GPNet model it ran."""
    rows = []
    for label, folder, model in CAMERAS:
        if not runs.has(folder):
            continue
        cells = _cells(_protocol_rate(runs, (folder,), "gpnet"), _protocol_rate(runs, (folder,), "antipodal"))
        rows.append([label, model, *cells, _where(folder)])
    for folder, model in CAMERA_CLUTTER:
        if not runs.has(folder):
            continue
        g, a = runs.clutter((folder,), "gpnet"), runs.clutter((folder,), "antipodal")
        for what, k, n in (("grasp success", "successes", "attempts"), ("cleared", "removed", "placed")):
            rows.append([f"clutter, pile of 5 x 20 rounds, `d435` + 10 mm / 1 deg, calibrated: {what}", model,
                         *_cells(rate(g[k], g[n]), rate(a[k], a[n])), _where(folder)])
    for folder, model in CAMERA_DEMO:
        if runs.has(folder):
            cells = _cells(_protocol_rate(runs, (folder,), "gpnet"), _protocol_rate(runs, (folder,), "antipodal"))
            rows.append(["over ROS (`gpnet demo`), 10 of the objects x 3, `d435` + 10 mm / 1 deg, calibrated", model,
                         *cells, _where(folder)])
    return _table(("camera (30 validation objects x 3 unless said)", "gpnet model", "gpnet", "antipodal",
                   "run folder"), rows)


def eval_table(runs: Runs) -> list[str]:
    rows = []
    for label, folder, name, model, base in EVAL_SETS:
        cells = _cells(f"{runs.sim_success(folder, name):.3f}", f"{runs.sim_success(base, 'antipodal'):.3f}")
        rows.append([label, model, *cells, _where(*dict.fromkeys((folder, base)))])
    return _table(("set (simulated success@10%)", "gpnet model", "gpnet", "antipodal", "run folder"), rows)


def headline_table(runs: Runs) -> list[str]:
    """The README's figures, each with the GPNet model that gave it (the rows of older runs
    were measured with v2: the shipped weights at 256 random contacts)."""
    both = (PROTOCOL_EVEN, PROTOCOL_ODD)
    demo, demo_model = MAKE_DEMO
    rows = [["`make demo`: 8 unseen objects x 3 trials, over ROS",
             *_cells(_protocol_rate(runs, (demo,), "gpnet"), _protocol_rate(runs, (demo,), "antipodal")), demo_model],
            ["lift protocol: 60 validation objects x 3, in process",
             *_cells(_protocol_rate(runs, both, "gpnet"), _protocol_rate(runs, both, "antipodal")), V2],
            ["the same 60 x 3 over ROS", _protocol_rate(runs, ROS30, "gpnet"), "–", V2],
            ["20 of them x 3 over ROS", *_cells(_protocol_rate(runs, (ROS10_EVEN, ROS10_ODD), "gpnet"),
                                                _protocol_rate(runs, (ROS10_EVEN, ROS10_ODD), "antipodal")), V2]]
    folder, model = CAMERA_HEADLINE
    rows.append(["the lift protocol with a D435 model and a 10 mm / 1 deg hand-eye error, calibrated: 30 x 3",
                 *_cells(_protocol_rate(runs, (folder,), "gpnet"), _protocol_rate(runs, (folder,), "antipodal")),
                 model])
    g, a = runs.clutter(tuple(CLUTTER.values()), "gpnet"), runs.clutter(tuple(CLUTTER.values()), "antipodal")
    rows.append(["clutter, pile of 5 x 20 rounds x 3 seeds: grasp success",
                 *_cells(rate(g["successes"], g["attempts"]), rate(a["successes"], a["attempts"])), V2])
    rows.append(["the same: objects cleared",
                 *_cells(rate(g["removed"], g["placed"]), rate(a["removed"], a["placed"])), V2])
    label, folder, name, model, base = EVAL_SETS[0]
    rows.append([f"simulated success@10%, {label.split(':')[0]}",
                 *_cells(f"{runs.sim_success(folder, name):.3f}", f"{runs.sim_success(base, 'antipodal'):.3f}"),
                 model])
    return _table(("what", "gpnet", "antipodal baseline", "gpnet model"), rows)


#: table name -> the function that writes its lines
TABLES: dict[str, Callable[[Runs], list[str]]] = {
    "protocol": protocol_table, "protocol_failures": failures_table, "agreement": agreement_table,
    "clutter": clutter_table, "ros": ros_table,
    "make_demo": make_demo_table, "eval": eval_table, "headline": headline_table, "cameras": camera_table}


def render(text: str, runs: Runs, name: str = "text") -> str:
    """``text`` with every marked table rewritten; ValueError on an unknown or unpaired marker."""
    blocks = list(_BLOCK.finditer(text))
    if len(_ANY_MARKER.findall(text)) != 2 * len(blocks):
        raise ValueError(f"{name}: a table marker without its pair")
    for m in blocks:
        if m.group(2) != m.group(5) or m.group(2) not in TABLES:
            raise ValueError(f"{name}: unknown or mismatched table marker {m.group(2)!r} / {m.group(5)!r}")
    return _BLOCK.sub(lambda m: m.group(1) + "\n".join(TABLES[m.group(2)](runs)) + "\n" + m.group(4), text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gpnet_ros.eval.results_tables", description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 when a file is not up to date")
    p.add_argument("--root", type=Path, default=ROOT, help="the repository root (default: this checkout)")
    args = p.parse_args(argv)
    runs, stale, used = Runs(args.root), [], set()
    for rel in FILES:
        path = args.root / rel
        old = path.read_text()
        used.update(m.group(2) for m in _BLOCK.finditer(old))
        new = render(old, runs, str(rel))
        if new == old:
            continue
        stale.append(str(rel))
        if args.check:
            diff = difflib.unified_diff(old.splitlines(True), new.splitlines(True), str(rel), "generated")
            sys.stdout.writelines(diff)
        else:
            atomic_write_text(path, new)
    if set(TABLES) - used:
        print(f"tables not placed in any of {[str(f) for f in FILES]}: {sorted(set(TABLES) - used)}", file=sys.stderr)
        return 1
    if args.check and stale:
        print(f"out of date: {', '.join(stale)}; run python -m gpnet_ros.eval.results_tables", file=sys.stderr)
        return 1
    print("rewrote " + ", ".join(stale) if stale else "tables up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
