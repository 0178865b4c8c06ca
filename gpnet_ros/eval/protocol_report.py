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
            "sim_speedup": sim / wall if wall > 0 else float("nan"), "failure_reasons": reasons,
            "retried": sum(int(r.get("attempts", 1)) > 1 for r in records),
            "retry_successes": sum(int(bool(r.get("retry_success", r["success"]))) for r in records)}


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


#: Record entries that only feed the pictures (arrays), left out of results.json.
_PICTURE_KEYS = ("cloud_camera", "image_rgb", "image_k")


def trial_outcome(rec: dict) -> str:
    """'SUCCESS' or 'fail (reason)', then the planning and execution times of a trial record."""
    text = "SUCCESS" if rec["success"] else f"fail ({rec['reason'] or 'no reason recorded'})"
    text += f", planning {rec['planning_s'] * 1e3:.0f} ms"
    if rec.get("execution_s"):
        text += f", execution {rec['execution_s']:.1f} s ({rec['sim_time_s']:.1f} s simulated)"
    return text


def write_results_json(results: dict[str, list[dict]], out_dir: Path, complete: bool = True,
                       calibration: str = "") -> dict:
    """``out_dir/results.json`` (summaries and records without clouds), written atomically, so a
    run that is killed keeps every trial written before; ``complete`` False marks a partial run;
    ``calibration``: the hand-eye calibration's answer at the start ("" when none ran).
    Returns the summaries."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sums = {p: summarize(r) for p, r in results.items()}
    plain = {p: [{k: v for k, v in rec.items() if k not in _PICTURE_KEYS} for rec in recs]
             for p, recs in results.items()}
    doc = {"summary": sums, "trials": plain, "complete": complete}
    if calibration:
        doc["calibration"] = calibration
    atomic_write_text(out_dir / "results.json", json.dumps(doc, indent=1, default=_jsonable))
    return sums


def write_report(results: dict[str, list[dict]], out_dir: Path, title: str = "Lift protocol in simulation",
                 calibration: str = "") -> dict:
    """results.json, results.md, and results_<planner>.png in ``out_dir``; returns the summaries.
    ``calibration``: the hand-eye calibration's answer at the start, kept in both files."""
    out_dir = Path(out_dir)
    sums = write_results_json(results, out_dir, calibration=calibration)
    md = [f"# {title}\n", markdown_table(results)]
    if calibration:
        md.append(f"\nHand-eye calibration at the start: {calibration}\n")
    for p, s in sums.items():
        md.append(f"\n{p}: median planning {s['median_planning_s']:.2f} s, "
                  f"median execution {s['median_execution_s']:.2f} s "
                  f"wall, simulation {s['sim_speedup']:.1f}x faster than real time during execution; failures: "
                  + (", ".join(f"{k} ({v})" for k, v in s["failure_reasons"].items()) or "none")
                  + (f"; with retries after a miss before the lift ({s['retried']} trials retried): "
                     f"{s['retry_successes']}/{s['trials']}" if s["retried"] else "") + "\n")
    agreement = agreement_table(results)
    if agreement:
        md.append("\n" + agreement)
    atomic_write_text(out_dir / "results.md", "".join(md))
    for p, recs in results.items():
        if any("cloud_camera" in r for r in recs):
            trial_grid(recs, out_dir / f"results_{p}.png", f"{title}: {p}")
    return sums


def agreement_table(results: dict[str, list[dict]]) -> str:
    """Markdown: per planner, the executed grasps by cell outcome (held through the protocol or
    not) and label-trial verdict (``label_trial`` of the records that have one); "" when none do."""
    rows = []
    for p, recs in results.items():
        rep = [r for r in recs if r.get("label_trial")]
        if not rep:
            continue
        labels = sorted({r["label_trial"] for r in rep})
        for ok in (True, False):
            sub = [r for r in rep if bool(r["success"]) == ok]
            counts = ", ".join(f"{lab} {sum(r['label_trial'] == lab for r in sub)}" for lab in labels)
            rows.append(f"| {p} | {'held' if ok else 'failed'} | {len(sub)} | {counts} |")
        agree = sum((r["label_trial"] == "SUCCESS") == bool(r["success"]) for r in rep)
        rows.append(f"| {p} | agreement | {len(rep)} | {agree}/{len(rep)} ({agree / len(rep):.0%}) |")
    if not rows:
        return ""
    return ("The executed grasp replayed in the label trial (gpnet eval's free gripper, same rest pose):\n\n"
            "| planner | cell outcome | grasps | label trial |\n|---|---|---|---|\n" + "\n".join(rows) + "\n")


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(type(x))


def trial_grid(records: list[dict], png: Path, title: str) -> Path:
    """One panel per trial: the camera cloud projected (pinhole, coloured by depth) with the
    executed grasp's gripper outline; green title for success, red for failure. Records with a
    colour image of the grasp (``image_rgb`` (H, W, 3) uint8 and ``image_k`` fx, fy, cx, cy)
    get a second panel beside it: the same window of that image."""
    plt = pyplot()
    objects = list(OrderedDict.fromkeys(r["object"] for r in records))
    per = 2 if any("image_rgb" in r for r in records) else 1
    cols = per * max(sum(1 for r in records if r["object"] == o) for o in objects)
    fig, axes = plt.subplots(len(objects), cols, figsize=(2.6 * cols, 2.2 * len(objects)), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    counters: dict = {}
    for r in records:
        i = objects.index(r["object"])
        j = counters.get(i, 0)
        counters[i] = j + 1
        window = _depth_panel(axes[i, per * j], r)
        if per == 2 and "image_rgb" in r:
            _colour_panel(axes[i, per * j + 1], r, window)
    fig.suptitle(title, fontsize=10)
    return save_figure(fig, png, dpi=90)


#: Half-size of a panel's window in normalised image coordinates (about 10 cm at 0.6 m).
_HALF_WINDOW = 0.16


def _depth_panel(ax, r: dict) -> np.ndarray:
    """The trial's camera cloud around the grasp, projected; returns the window centre (x/z, y/z)."""
    pts = np.asarray(r.get("cloud_camera", np.zeros((0, 3))), dtype=float)
    pts = pts[pts[:, 2] > 1e-3] if len(pts) else pts
    G = r.get("grasp_camera")
    G = np.asarray(G, dtype=float) if G is not None and len(G) else None
    uv = pts[:, :2] / pts[:, 2:3] if len(pts) else np.zeros((0, 2))
    centre = G[:2, 3] / G[2, 3] if G is not None else (np.median(uv, axis=0) if len(uv) else np.zeros(2))
    half = _HALF_WINDOW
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
    return np.asarray(centre, float)


def _colour_panel(ax, r: dict, centre: np.ndarray) -> None:
    """The colour image at the grasp, cropped to the depth panel's window (pixels from fx, fy, cx, cy)."""
    img = np.asarray(r["image_rgb"], dtype=np.uint8)
    fx, fy, cx, cy = (float(v) for v in r["image_k"])
    h, w = img.shape[:2]
    u0, u1 = fx * (centre[0] - _HALF_WINDOW) + cx, fx * (centre[0] + _HALF_WINDOW) + cx
    v0, v1 = fy * (centre[1] - _HALF_WINDOW) + cy, fy * (centre[1] + _HALF_WINDOW) + cy
    ax.imshow(img, interpolation="bilinear")
    ax.set_xlim(max(u0, -0.5), min(u1, w - 0.5))
    ax.set_ylim(min(v1, h - 0.5), max(v0, -0.5))
    ax.set_title("at the grasp (colour)", fontsize=7)
