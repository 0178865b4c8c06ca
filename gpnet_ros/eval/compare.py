"""Paired comparison of planners evaluated on the same views, across ``gpnet eval`` runs.

Each planner is named ``RESULTS:PLANNER`` (a results.json written by ``gpnet eval`` and a planner
in it). Two runs pair when they evaluated the same objects with the same views: the same
object names, views per object, seed, camera and trial reset (evaluation is a function of those
and the planner, so a model evaluated today pairs with one evaluated in another session). The
difference is the mean over objects of ``a - b`` (each object's rate the mean over its views),
with a 95 % percentile bootstrap interval over objects; its **resolution** is the interval's
half-width: differences smaller than that are not resolved by the set.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from gpnet_ros.eval.metrics import PairedDifference, paired_difference


class CompareError(ValueError):
    """Two runs that cannot be paired, or a planner or metric a run lacks."""


@dataclass(frozen=True)
class PlannerRates:
    """One planner's per-object rates (object name -> rate) in one run, and what the run was."""

    label: str             # RESULTS:PLANNER as given
    metric: str            # the rate read: sim_success, rule_success or rule_coverage ...
    k: int                 # ... at k %
    rates: dict[str, float]
    views: dict[str, int]  # views per object
    setup: dict            # seed, views per object, camera, data description


@dataclass(frozen=True)
class Comparison:
    """``a - b`` on the objects both runs share (they must share all of them)."""

    a: str
    b: str
    metric: str
    k: int
    objects: int
    views: int
    mean_a: float
    mean_b: float
    difference: PairedDifference

    @property
    def resolution(self) -> float:
        """Half-width of the interval."""
        return (self.difference.high - self.difference.low) / 2


def load_rates(spec: str, metric: str = "sim_success", k: int = 10) -> PlannerRates:
    """The rates of ``spec`` = ``RESULTS:PLANNER`` (CompareError naming what is missing)."""
    path, sep, planner = spec.rpartition(":")
    if not sep or not path or not planner:
        raise CompareError(f"{spec!r}: give RESULTS:PLANNER, e.g. runs/val8/results.json:gpnet")
    try:
        results = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise CompareError(f"{path}: not a readable results.json ({exc})") from None
    planners = results.get("planners", {})
    if planner not in planners:
        raise CompareError(f"{path} has no planner {planner!r}; it has {sorted(planners)}")
    rates = {}
    for name, row in planners[planner]["per_object"].items():
        by_k = row.get(metric)
        if by_k is None:
            raise CompareError(f"{spec}: object {name} has no {metric} (evaluated with --no-sim?)")
        rate = by_k.get(str(k), by_k.get(k))
        if rate is None:
            raise CompareError(f"{spec}: object {name} has no {metric}@{k}% (it has k = {sorted(by_k)})")
        rates[name] = float(rate)
    config, data = results.get("config", {}), results.get("data", {})
    setup = {"seed": config.get("seed"), "views_per_object": config.get("views_per_object"),
             "camera": data.get("camera"), "description": data.get("description"),
             "trial_reset": config.get("trial_reset", 1)}   # runs before it was recorded: 1
    views = {o["name"]: o["views"] for o in results.get("objects", [])}
    return PlannerRates(spec, metric, k, rates, views, setup)


def compare(a: PlannerRates, b: PlannerRates) -> Comparison:
    """``a - b`` (CompareError when the two are other rates or were not evaluated on the same
    objects and views)."""
    if (a.metric, a.k) != (b.metric, b.k):
        raise CompareError(f"{a.label} is {a.metric}@{a.k}%, {b.label} {b.metric}@{b.k}%")
    for key in ("seed", "views_per_object", "camera", "trial_reset"):
        if a.setup[key] != b.setup[key]:
            raise CompareError(f"{a.label} and {b.label} differ in {key}: {a.setup[key]!r} against {b.setup[key]!r}")
    if set(a.rates) != set(b.rates):
        only = sorted(set(a.rates) ^ set(b.rates))
        raise CompareError(f"{a.label} and {b.label} were evaluated on other objects ({len(only)} not in both, "
                           f"e.g. {only[:3]})")
    names = sorted(a.rates)
    if any(a.views.get(n) != b.views.get(n) for n in names):
        raise CompareError(f"{a.label} and {b.label} have other numbers of views of some object")
    ra, rb = [a.rates[n] for n in names], [b.rates[n] for n in names]
    return Comparison(a.label, b.label, a.metric, a.k, len(names), int(sum(a.views.get(n, 0) for n in names)),
                      sum(ra) / len(ra), sum(rb) / len(rb), paired_difference(ra, rb))


def comparison_table(comparisons: list[Comparison]) -> str:
    """Markdown: one row per comparison, with its interval and resolution."""
    lines = ["| a | b | a | b | a - b | 95 % interval | resolution (half-width) | objects | views |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c in comparisons:
        d = c.difference
        lines.append(f"| {c.a} | {c.b} | {c.mean_a:.3f} | {c.mean_b:.3f} | {d.mean:+.3f} "
                     f"| [{d.low:+.3f}, {d.high:+.3f}] | {c.resolution:.3f} | {c.objects} | {c.views} |")
    return "\n".join(lines) + "\n"
