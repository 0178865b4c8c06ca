"""Write evaluation results: results.json (every figure), a markdown table like the paper's
Tables 1 and 3, and a PNG plot of success@k% and coverage@k% per planner."""
from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import numpy as np

from gpnet_ros import __version__
from gpnet_ros.core.figures import pyplot, save_figure
from gpnet_ros.eval.metrics import paired_difference

METRICS = (("rule_success", "success"), ("rule_coverage", "coverage"), ("sim_success", "sim success"))
#: (metric, k) pairs of the paired comparison against the reference planner.
PAIRED = (("rule_success", 10), ("rule_coverage", 100), ("sim_success", 10))


def versions() -> dict:
    out = {"gpnet_ros": __version__, "python": sys.version.split()[0], "platform": platform.platform()}
    for mod in ("numpy", "torch", "pybullet", "open3d"):
        try:
            out[mod] = getattr(__import__(mod), "__version__", "installed")
        except ImportError:
            pass
    return out


def _fmt(d: dict | None, k) -> str:
    v = _rate(d, k)
    return "–" if v is None else f"{v:.3f}"


def _overall_table(results: dict, key: str) -> list[str]:
    """Markdown rows (header first) of every planner's ``key`` rates (``overall`` or
    ``overall_graspable``; results written before the latter existed fall back to the former)."""
    ks = results["config"]["ks"]
    head = ["planner"] + [f"{label}@{k}%" for _, label in METRICS for k in ks]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, r in results["planners"].items():
        o = r.get(key) or r["overall"]
        lines.append("| " + " | ".join([name] + [_fmt(o[m], k) for m, _ in METRICS for k in ks]) + " |")
    return lines + [""]


def markdown_table(results: dict, title: str = "") -> str:
    ks = results["config"]["ks"]
    lines = [f"### {title}" if title else "", ""] + _overall_table(results, "overall")
    ungraspable = [o["name"] for o in results.get("objects", []) if o.get("ground_truth_positives") == 0]
    if ungraspable and results["planners"]:
        lines += [f"Graspable objects only, without the {len(ungraspable)} whose ground truth has no positive "
                  f"({', '.join(ungraspable)}; every planner scores 0 there):", ""]
        lines += _overall_table(results, "overall_graspable")
    cats = sorted({c for r in results["planners"].values() for c in r["by_category"]})
    if len(cats) > 1 or results["planners"]:
        lines += ["Per category (sim success@10% / rule-based success@10% / coverage@100%):", "",
                  "| category | " + " | ".join(results["planners"]) + " |",
                  "|" + "---|" * (len(results["planners"]) + 1)]
        for c in cats:
            cells = []
            for r in results["planners"].values():
                b = r["by_category"].get(c, {})
                cells.append(f"{_fmt(b.get('sim_success'), ks[0])} / {_fmt(b.get('rule_success'), ks[0])} / "
                             f"{_fmt(b.get('rule_coverage'), ks[-1])}")
            lines.append(f"| {c} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += _paired_lines(results)
    first = next(iter(results["planners"].values()), None)
    if first:
        c = first["counts"]
        lat = ", ".join(f"{n} {r['latency_median_s'] * 1e3:.0f} ms" for n, r in results["planners"].items()
                        if r["latency_median_s"] is not None)
        lines.append(f"{c['objects']} objects, {c['views']} views; grasps evaluated: "
                     + ", ".join(f"{n} {r['counts']['grasps_evaluated']}" for n, r in results["planners"].items())
                     + f"; median planning latency per view: {lat}.")
    return "\n".join(lines) + "\n"


def _paired_lines(results: dict, reference: str = "antipodal") -> list[str]:
    """Each other planner minus ``reference``, object by object (same objects, same views),
    with a 95% bootstrap interval over objects: whether a difference is more than noise."""
    planners = results["planners"]
    if reference not in planners or len(planners) < 2:
        return []
    ref = planners[reference]["per_object"]
    lines = [f"Paired differences against {reference} (mean over objects of planner - {reference}; "
             "95% bootstrap interval over objects, 2000 resamples):", "",
             "| planner | " + " | ".join(f"{dict(METRICS)[m]}@{k}%" for m, k in PAIRED) + " |",
             "|" + "---|" * (len(PAIRED) + 1)]
    for name, r in planners.items():
        if name == reference:
            continue
        cells = []
        for m, k in PAIRED:
            pairs = [(_rate(row[m], k), _rate(ref[o][m], k)) for o, row in r["per_object"].items() if o in ref]
            pairs = [p for p in pairs if None not in p]
            if not pairs:
                cells.append("–")
                continue
            d = paired_difference(*zip(*pairs, strict=True))
            cells.append(f"{d.mean:+.3f} [{d.low:+.3f}, {d.high:+.3f}]")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines + [""]


def _rate(d: dict | None, k) -> float | None:
    return None if d is None else d.get(k, d.get(str(k)))


def plot(results: dict, png: Path, title: str = "") -> Path:
    plt = pyplot()

    ks = results["config"]["ks"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharey=True)
    for ax, (m, label) in zip(axes, METRICS, strict=True):
        for name, r in results["planners"].items():
            d = r["overall"][m]
            if d is None:
                continue
            ax.plot(ks, [d.get(k, d.get(str(k))) for k in ks], marker="o", label=name)
        ax.set_title(label + "@k%")
        ax.set_xlabel("k [%]")
        ax.set_xticks(ks)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("rate")
    drawn = [ax for ax in axes if ax.get_legend_handles_labels()[0]]   # objects without ground truth
    if drawn:                                                            # have no rule-based curves
        drawn[0].legend()
    if title:
        fig.suptitle(title)
    return save_figure(fig, png)


def write_report(results: dict, out_dir: Path, title: str = "", data: dict | None = None) -> dict[str, Path]:
    """``results.json``, ``table.md`` and ``plot.png`` in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    payload = dict(results)
    payload["versions"] = versions()
    payload["data"] = data or {}
    (out_dir / "results.json").write_text(json.dumps(payload, indent=1, sort_keys=True, default=_jsonable))
    (out_dir / "table.md").write_text(markdown_table(results, title))
    return {"json": out_dir / "results.json", "table": out_dir / "table.md",
            "plot": plot(results, out_dir / "plot.png", title)}


def _jsonable(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
