"""gpnet_ros.eval.compare: paired differences across gpnet eval runs, refused where the runs
did not see the same objects and views."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from gpnet_ros.eval.compare import CompareError, compare, comparison_table, load_rates


def _results(path, planner, rates, camera=None, views=8, seed=0, trial_reset=2):
    """A results.json as gpnet eval writes it, with per-object sim_success@10 ``rates``
    (``trial_reset`` None: a run from before it was recorded)."""
    config = {"seed": seed, "views_per_object": views}
    if trial_reset is not None:
        config["trial_reset"] = trial_reset
    doc = {"config": config,
           "data": {"camera": camera, "description": "labels val"},
           "objects": [{"name": n, "views": views} for n in rates],
           "planners": {planner: {"per_object": {n: {"sim_success": {"10": r}} for n, r in rates.items()}}}}
    path.write_text(json.dumps(doc))
    return f"{path}:{planner}"


def test_the_difference_is_paired_object_by_object(tmp_path):
    rng = np.random.default_rng(0)
    base = {f"o{i}": float(v) for i, v in enumerate(rng.uniform(0.3, 1.0, 120))}
    better = {n: min(1.0, r + 0.05) for n, r in base.items()}
    a = load_rates(_results(tmp_path / "a.json", "v4", better))
    b = load_rates(_results(tmp_path / "b.json", "v2", base))
    c = compare(a, b)
    want = np.mean([better[n] - base[n] for n in base])
    assert c.difference.mean == pytest.approx(want) and c.objects == 120 and c.views == 960
    # the same shift on every object: the interval is tight around it (pairing removes the spread
    # between objects, which an unpaired interval would keep)
    assert c.difference.low > 0.03 and c.resolution < 0.01
    assert "| +0.0" in comparison_table([c]) and c.mean_a > c.mean_b


def test_runs_of_other_views_are_refused(tmp_path):
    rates = {"o1": 0.5, "o2": 0.7}
    ref = load_rates(_results(tmp_path / "ref.json", "v2", rates))
    for kwargs, why in (({"camera": "d435"}, "camera"), ({"views": 4}, "views_per_object"), ({"seed": 1}, "seed"),
                        ({"trial_reset": None}, "trial_reset: 1 against 2")):
        other = load_rates(_results(tmp_path / "o.json", "v4", rates, **kwargs))
        with pytest.raises(CompareError, match=why):
            compare(other, ref)
    fewer = load_rates(_results(tmp_path / "f.json", "v4", {"o1": 0.5}))
    with pytest.raises(CompareError, match="other objects"):
        compare(fewer, ref)
    with pytest.raises(CompareError, match="sim_success@10%"):   # two rates that are not the same metric
        compare(replace(ref, k=30), ref)
    with pytest.raises(CompareError, match="sim_success@30%"):
        load_rates(f"{tmp_path / 'ref.json'}:v2", k=30)
    with pytest.raises(CompareError, match="RESULTS:PLANNER"):
        load_rates("no_planner_named")
    with pytest.raises(CompareError, match="no planner 'v9'"):
        load_rates(f"{tmp_path / 'ref.json'}:v9")
