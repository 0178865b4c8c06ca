"""Reports of the lift protocol (the paper's Table 4 in simulation): per-object k/n, overall %,
timing, failure reasons; markdown, JSON and a PNG of one camera frame per trial with the
executed grasp drawn. ROS-free: records are plain dicts (see gpnet_ros.eval.grasp_protocol).

A record: object, trial, success, reason, grasp_index, planning_s, execution_s, sim_time_s,
cloud_camera (M,3) optional, grasp_camera (4,4) optional, width.
"""
from __future__ import annotations

import json
from collections import OrderedDict
from pathlib import Path

import numpy as np

from gpnet_ros.core.atomic_io import atomic_write_text
from gpnet_ros.core.figures import pyplot, save_figure
from gpnet_ros.core.gripper_outline import gripper_segments


def summarize(records: list[dict]) -> dict:
    """Per object successes/trials, overall rate, median timings, sim speed-up, failure reasons."""
    per: OrderedDict = OrderedDict()
    for r in records:
        s = per.setdefault(r["object"], {"success": 0, "trials": 0})
        s["trials"] += 1
        s["success"] += int(bool(r["success"]))
    n = len(records)
    ok = sum(int(bool(r["success"])) for r in records)
    sim = sum(float(r.get("sim_time_s", 0.0)) for r in records)
    wall = sum(float(r.get("execution_s", 0.0)) for r in records)
    reasons: dict = {}
    for r in records:
        if not r["success"]:
            key = str(r.get("reason", "")).split(":")[0][:60] or "unknown"
            reasons[key] = reasons.get(key, 0) + 1
    return {"per_object": per, "trials": n, "successes": ok, "success_rate": ok / n if n else float("nan"),
            "median_planning_s": float(np.median([r.get("planning_s", 0.0) for r in records])) if n else float("nan"),
            "median_execution_s": float(np.median([r.get("execution_s", 0.0) for r in records])) if n else float("nan"),
            "sim_speedup": sim / wall if wall > 0 else float("nan"), "failure_reasons": reasons}


def markdown_table(results: dict[str, list[dict]]) -> str:
    """Objects as rows, one column per planner: k/n per object, then the overall rate."""
    planners = list(results)
    sums = {p: summarize(results[p]) for p in planners}
    objects: list = []
    for p in planners:
        objects += [o for o in sums[p]["per_object"] if o not in objects]
    lines = ["| object | " + " | ".join(planners) + " |", "|---|" + "---|" * len(planners)]
    for o in objects:
        cells = []
        for p in planners:
            s = sums[p]["per_object"].get(o)
            cells.append(f"{s['success']}/{s['trials']}" if s else "-")
        lines.append(f"| {o} | " + " | ".join(cells) + " |")
    lines.append("| **overall** | " + " | ".join(
        f"**{100 * sums[p]['success_rate']:.1f}%** ({sums[p]['successes']}/{sums[p]['trials']})"
        for p in planners) + " |")
    return "\n".join(lines) + "\n"


def write_results_json(results: dict[str, list[dict]], out_dir: Path, complete: bool = True) -> dict:
    """``out_dir/results.json`` (summaries and records without clouds), written atomically, so a
    run that is killed keeps every trial written before; ``complete`` False marks a partial run.
    Returns the summaries."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sums = {p: summarize(r) for p, r in results.items()}
    plain = {p: [{k: v for k, v in rec.items() if k != "cloud_camera"} for rec in recs] for p, recs in results.items()}
    atomic_write_text(out_dir / "results.json", json.dumps({"summary": sums, "trials": plain, "complete": complete},
                                                           indent=1, default=_jsonable))
    return sums


def write_report(results: dict[str, list[dict]], out_dir: Path, title: str = "Lift protocol in simulation") -> dict:
    """results.json, results.md, and results_<planner>.png in ``out_dir``; returns the summaries."""
    out_dir = Path(out_dir)
    sums = write_results_json(results, out_dir)
    md = [f"# {title}\n", markdown_table(results)]
    for p, s in sums.items():
        md.append(f"\n{p}: median planning {s['median_planning_s']:.2f} s, "
                  f"median execution {s['median_execution_s']:.2f} s "
                  f"wall, simulation {s['sim_speedup']:.1f}x faster than real time during execution; failures: "
                  + (", ".join(f"{k} ({v})" for k, v in s["failure_reasons"].items()) or "none") + "\n")
    atomic_write_text(out_dir / "results.md", "".join(md))
    for p, recs in results.items():
        if any("cloud_camera" in r for r in recs):
            trial_grid(recs, out_dir / f"results_{p}.png", f"{title}: {p}")
    return sums


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(type(x))


def trial_grid(records: list[dict], png: Path, title: str) -> Path:
    """One panel per trial: the camera cloud projected (pinhole, coloured by depth) with the
    executed grasp's gripper outline; green title for success, red for failure."""
    plt = pyplot()
    objects = list(OrderedDict.fromkeys(r["object"] for r in records))
    cols = max(sum(1 for r in records if r["object"] == o) for o in objects)
    fig, axes = plt.subplots(len(objects), cols, figsize=(2.6 * cols, 2.2 * len(objects)), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    counters: dict = {}
    for r in records:
        i = objects.index(r["object"])
        j = counters.get(i, 0)
        counters[i] = j + 1
        ax = axes[i, j]
        pts = np.asarray(r.get("cloud_camera", np.zeros((0, 3))), dtype=float)
        pts = pts[pts[:, 2] > 1e-3] if len(pts) else pts
        G = r.get("grasp_camera")
        G = np.asarray(G, dtype=float) if G is not None and len(G) else None
        uv = pts[:, :2] / pts[:, 2:3] if len(pts) else np.zeros((0, 2))
        centre = G[:2, 3] / G[2, 3] if G is not None else (np.median(uv, axis=0) if len(uv) else np.zeros(2))
        half = 0.16  # normalised image coordinates (about 10 cm at 0.6 m)
        win = np.all(np.abs(uv - centre) < half, axis=1) if len(uv) else np.zeros(0, bool)
        if win.any():
            z = pts[win, 2]
            ax.scatter(uv[win, 0], uv[win, 1], c=z, s=1.5, cmap="viridis_r",
                       vmin=np.percentile(z, 2), vmax=np.percentile(z, 98), linewidths=0)
        if G is not None:
            seg = gripper_segments(G[None, :3, 3], G[None, :3, :3], [float(r.get("width", 0.08))])[0]
            for a, b in seg:
                if a[2] > 1e-3 and b[2] > 1e-3:
                    ax.plot([a[0] / a[2], b[0] / b[2]], [a[1] / a[2], b[1] / b[2]],
                            color="red" if not r["success"] else "lime", lw=2)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] + half, centre[1] - half)
        ax.set_aspect("equal")
        ax.set_title(f"{r['object']} #{r['trial']}: {'success' if r['success'] else 'fail'}", fontsize=7,
                     color="green" if r["success"] else "red")
    fig.suptitle(title, fontsize=10)
    return save_figure(fig, png, dpi=90)
