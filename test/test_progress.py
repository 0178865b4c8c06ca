"""Progress: plain lines (no carriage returns) when the output is not a terminal."""
from __future__ import annotations

import io

from gpnet_ros.core.progress import Progress


def test_plain_lines_with_rate_eta_and_a_final_line():
    out = io.StringIO()
    items = list(Progress(range(5), desc="eval", unit="view", stream=out, every_s=0.0))
    assert items == [0, 1, 2, 3, 4]
    text = out.getvalue()
    assert "\r" not in text
    lines = text.strip().splitlines()
    assert lines[0].startswith("[eval] 1/5 views (20%)") and "ETA" in lines[0]
    assert lines[-1].startswith("[eval] 5/5 views (100%)") and "done in" in lines[-1]


def test_resumed_counts_postfix_and_disable():
    out = io.StringIO()
    bar = Progress(total=10, initial=4, desc="train", unit="step", stream=out, every_s=3600.0)
    bar.update(2)
    bar.set_postfix(loss="1.23")
    assert out.getvalue() == ""            # not yet time for a line
    bar.close()
    bar.close()                            # once only
    assert out.getvalue().strip().splitlines() == [out.getvalue().strip()]
    assert out.getvalue().startswith("[train] 6/10 steps (60%)") and "loss=1.23" in out.getvalue()
    quiet = io.StringIO()
    Progress(total=3, stream=quiet, disable=True, every_s=0.0).update(3)
    assert quiet.getvalue() == ""
