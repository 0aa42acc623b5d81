"""What the figures draw: each artist against the data it stands for (no pixel tests)."""

from __future__ import annotations

import itertools

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from gasbench.pipeline import plan_scenario
from gasbench.plots import plot_plan
from gasbench.scenario import load_scenario


@pytest.fixture(scope="module")
def indoor():
    res = plan_scenario(load_scenario("indoor"))
    return res.problem.grid, res.plan


def _circles(ax):
    """The visit-order circles: ``{number: (centre [px], radius [px], text)}``."""
    out = {}
    for t in ax.texts:
        if t.get_text().isdigit() and t.get_bbox_patch() is not None:
            e = t.get_bbox_patch().get_window_extent()
            out[int(t.get_text())] = (np.array([(e.x0 + e.x1) / 2, (e.y0 + e.y1) / 2]), max(e.width, e.height) / 2, t)
    return out


def test_visit_numbers_do_not_cover_each_other(indoor):
    # indoor's configurations 16 and 18 stand 0.5 m apart: 18's circle hid the 1 of 16
    grid, plan = indoor
    fig = plot_plan(grid, plan)
    fig.draw_without_rendering()
    ax = fig.axes[0]
    circles = _circles(ax)
    assert sorted(circles) == list(range(1, len(plan.steps) + 1))  # every number once
    for (i, (ci, ri, _)), (j, (cj, rj, _)) in itertools.combinations(circles.items(), 2):
        assert np.hypot(*(ci - cj)) >= ri + rj, f"visit numbers {i} and {j} overlap"
    box = ax.get_window_extent()
    lines = [np.c_[line.get_xdata(), line.get_ydata()] for line in ax.lines]
    moved = 0
    for k, step in enumerate(plan.steps, start=1):
        centre, r, text = circles[k]
        assert box.x0 <= centre[0] - r and centre[0] + r <= box.x1 and box.y0 <= centre[1] - r  # on the map
        x, y = text.get_position()
        if (x, y) != (step.x, step.y):  # moved beside its pose, and joined to it
            moved += 1
            assert any(len(v) == 2 and np.allclose(v, [(step.x, step.y), (x, y)]) for v in lines), k
    assert 0 < moved < len(plan.steps) // 2  # only the crowded ones move


def _outcomes(n: int, positive: list[int], false_positive: list[int], false_negative: list[int]):
    import pandas as pd

    flags = {name: np.isin(np.arange(n), which) for name, which in
             (("positive", positive), ("false_positive", false_positive), ("false_negative", false_negative))}
    return pd.DataFrame({"step": np.arange(n), **flags})


def test_false_positives_differ_from_true_positives_by_more_than_hue(indoor):
    # green and orange at the sectors' alpha are the same grey (0.911 against 0.912) and
    # nearly one colour to a protanope: the false positives carry a hatch as well
    from matplotlib.collections import PatchCollection

    from gasbench.plots import FALSE_POSITIVE_HATCH, plot_trial

    grid, plan = indoor
    conf = _outcomes(len(plan.steps), positive=[0, 1, 2, 5], false_positive=[1, 5], false_negative=[3])
    fig = plot_trial(grid, plan, conf, np.array([[10.25, 5.25]]))
    ax = fig.axes[0]
    sectors = {pc.get_label(): pc for pc in ax.collections if isinstance(pc, PatchCollection)}
    assert len(sectors["false positive"].get_paths()) == 2 and len(sectors["true positive"].get_paths()) == 2
    assert sectors["false positive"].get_hatch() == FALSE_POSITIVE_HATCH
    assert not sectors["true positive"].get_hatch() and not sectors["negative"].get_hatch()
    handles = {h.get_label(): h for h in fig.legends[0].legend_handles}
    assert handles["false positive"].get_hatch() == FALSE_POSITIVE_HATCH and not handles["true positive"].get_hatch()
