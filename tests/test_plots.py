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
    return res.problem.grid, res.plan, res.problem.cands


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
    grid, plan, _ = indoor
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



def test_a_moved_visit_number_leaves_its_heading_arrow_in_view(indoor):
    # a circle moved beside its configuration goes behind the heading first: placed ahead
    # of it, indoor's 15 hid its own arrow, and the test above still passed
    from matplotlib.text import Annotation

    grid, plan, _ = indoor
    fig = plot_plan(grid, plan)
    fig.draw_without_rendering()
    ax = fig.axes[0]
    arrows = [t for t in ax.texts if isinstance(t, Annotation)]  # one per step, in step order
    assert len(arrows) == len(plan.steps)
    moved = 0
    for k, (step, arrow) in enumerate(zip(plan.steps, arrows, strict=True), start=1):
        centre, r, text = _circles(ax)[k]
        if text.get_position() == (step.x, step.y):
            continue
        moved += 1
        tail, head = ax.transData.transform([arrow.xyann, arrow.xy])  # [px]
        assert np.allclose(arrow.xyann, (step.x, step.y))
        d = head - tail
        nearest = tail + np.clip(np.dot(centre - tail, d) / np.dot(d, d), 0.0, 1.0) * d
        assert np.hypot(*(centre - nearest)) >= r, f"visit number {k} covers its heading arrow"
    assert moved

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

    grid, plan, _ = indoor
    conf = _outcomes(len(plan.steps), positive=[0, 1, 2, 5], false_positive=[1, 5], false_negative=[3])
    fig = plot_trial(grid, plan, conf, np.array([[10.25, 5.25]]))
    ax = fig.axes[0]
    sectors = {pc.get_label(): pc for pc in ax.collections if isinstance(pc, PatchCollection)}
    assert len(sectors["false positive"].get_paths()) == 2 and len(sectors["true positive"].get_paths()) == 2
    assert sectors["false positive"].get_hatch() == FALSE_POSITIVE_HATCH
    assert not sectors["true positive"].get_hatch() and not sectors["negative"].get_hatch()
    handles = {h.get_label(): h for h in fig.legends[0].legend_handles}
    assert handles["false positive"].get_hatch() == FALSE_POSITIVE_HATCH and not handles["true positive"].get_hatch()


def test_trial_figure_pairs_configurations_with_plan_steps_by_their_step_column(indoor):
    from matplotlib.collections import PatchCollection

    from gasbench.plots import plot_trial

    grid, plan, _ = indoor
    conf = _outcomes(len(plan.steps), positive=[0, 1, 2, 5], false_positive=[1, 5], false_negative=[3])
    conf["candidate"] = [st.candidate for st in plan.steps]

    def sectors(frame):
        ax = plot_trial(grid, plan, frame, np.array([[10.25, 5.25]])).axes[0]
        return {pc.get_label(): [p.vertices.round(6).tolist() for p in pc.get_paths()]
                for pc in ax.collections if isinstance(pc, PatchCollection)}

    assert sectors(conf.iloc[::-1]) == sectors(conf)  # a re-sorted frame draws the same figure
    swapped = conf.copy()
    swapped.loc[[0, 1], "candidate"] = swapped.loc[[1, 0], "candidate"].to_numpy()
    with pytest.raises(ValueError, match="step 0 is candidate"):
        plot_trial(grid, plan, swapped, np.empty((0, 2)))
    with pytest.raises(ValueError, match="number the plan's steps"):
        plot_trial(grid, plan, conf.assign(step=conf["step"] + 1), np.empty((0, 2)))
    with pytest.raises(ValueError, match="rows; the plan has"):
        plot_trial(grid, plan, conf.iloc[1:], np.empty((0, 2)))


def test_missed_sources_are_crosses_and_run_passes_which_were_missed(indoor, tmp_path, monkeypatch):
    import pandas as pd
    from matplotlib.collections import PathCollection

    import gasbench.plots as plots
    from gasbench.cli import main

    grid, plan, _ = indoor
    conf = _outcomes(len(plan.steps), positive=[0], false_positive=[], false_negative=[3])
    src = np.array([[10.25, 5.25], [39.25, 6.75], [22.25, 9.25]])
    fig = plots.plot_trial(grid, plan, conf, src, detected=np.array([True, False, True]))
    dots = {c.get_label(): c.get_offsets() for c in fig.axes[0].collections if isinstance(c, PathCollection)}
    np.testing.assert_array_equal(dots["gas source, missed"], src[[1]])
    np.testing.assert_array_equal(dots["gas source, detected"], src[[0, 2]])
    labels = [h.get_label() for h in fig.legends[0].legend_handles]
    assert "gas source, missed" in labels and "gas source, detected" in labels
    with pytest.raises(ValueError, match="one flag per source"):
        plots.plot_trial(grid, plan, conf, src, detected=np.array([True, False]))
    # gasbench run draws each trial's leaks where sources.csv puts them, with its detected flags
    drawn = []
    real = plots.plot_trial

    def spy(grid, plan, configurations, sources, **kw):
        drawn.append((np.asarray(sources), kw.get("detected")))
        return real(grid, plan, configurations, sources, **kw)

    monkeypatch.setattr(plots, "plot_trial", spy)
    out = tmp_path / "run"
    assert main(["run", "random-8", "--radius", "3", "--set", "gas.sources.count=2", "--trials", "2",
                 "--out", str(out)]) == 0
    leaks = pd.read_csv(out / "sources.csv")
    assert len(drawn) == 2
    for (xy, flags), (_, want) in zip(drawn, leaks.groupby("seed", sort=True), strict=True):
        np.testing.assert_array_equal(xy, want[["x", "y"]].to_numpy())
        np.testing.assert_array_equal(flags, want["detected"].to_numpy(dtype=bool))


def test_the_gas_leaves_obstacles_in_view():
    # outdoor's plume runs through trees (53 tree cells above 5 ppm in trial 1): drawn over
    # them, it hid where they stand
    from matplotlib.colors import LogNorm

    from gasbench.plots import GAS_FLOOR_PPM, plot_trial
    from gasbench.scenario import scenario_from_dict

    s = scenario_from_dict({"name": "trees", "map": {"ascii": ".....\n..#..\n.....\n", "cell_size_m": 1.0},
                            "sensing": {"headings": 4, "radius_m": 3.0, "fov_deg": 90.0},
                            "motion": {"start": [0.5, 0.5, 0.0]}}, where="test")
    res = plan_scenario(s)
    grid = res.problem.grid
    assert grid.occupied.sum() == 1
    gas = np.full(grid.shape, 50.0)
    gas[0, 0] = 1.0  # below the floor
    conf = _outcomes(len(res.plan.steps), [], [], [])
    fig = plot_trial(grid, res.plan, conf, np.empty((0, 2)), gas=gas)
    (image,) = [im for im in fig.axes[0].images if isinstance(im.norm, LogNorm)]
    np.testing.assert_array_equal(image.get_array().mask, (gas < GAS_FLOOR_PPM) | grid.occupied)


def test_readings_above_the_colour_scale_say_so(indoor):
    # the scale stops at the 99.5th percentile: indoor's top beam read 17,926 ppm·m on a
    # bar ending at 6100, with nothing to say the scale was cut
    from types import SimpleNamespace

    from gasbench.plots import plot_execution

    grid, _, _ = indoor
    reading = np.r_[np.linspace(100.0, 2000.0, 300), 17926.0]
    n = reading.size
    beams = {"reading": reading, "origin": np.tile([5.0, 10.0, 1.0], (n, 1)),
             "end": np.c_[np.linspace(6, 14, n), np.full(n, 10.5), np.zeros(n)]}
    ex = SimpleNamespace(beams=beams)
    for vmax, threshold, extend in ((None, 1000.0, "max"), (20000.0, 1000.0, "neither"), (None, 30000.0, "neither")):
        fig = plot_execution(grid, ex, vmax=vmax, threshold=threshold)
        (lc,) = [c for c in fig.axes[0].collections if c.get_array() is not None]
        assert (reading.max() > lc.get_clim()[1]) == (extend == "max")
        assert lc.colorbar.extend == extend, (vmax, threshold)


def test_with_the_candidates_each_configuration_fills_the_cells_it_sees(indoor):
    # indoor, seed 4: configuration 7 (31.75, 10.75, east) read positive with no leak in
    # what it sees, but the leak at (39.25, 6.69) lies in its sector, behind the corridor
    # wall; filled as a whole sector, the false positive held a leak
    from matplotlib.collections import PatchCollection

    from gasbench.plots import FALSE_POSITIVE_HATCH, plot_trial

    grid, plan, cands = indoor
    fp = next(i for i, s in enumerate(plan.steps) if (s.x, s.y, s.heading) == (31.75, 10.75, 0))
    tp = [0, 2]
    conf = _outcomes(len(plan.steps), positive=[*tp, fp], false_positive=[fp], false_negative=[])
    leak = np.array([[39.25, 6.6875]])
    fig = plot_trial(grid, plan, conf, leak, cands=cands)
    ax = fig.axes[0]
    drawn = {pc.get_label(): pc for pc in ax.collections if isinstance(pc, PatchCollection)}
    (sector,) = drawn["false positive sectors"].get_paths()
    assert sector.contains_point(leak[0])  # the leak is in the sector ...
    assert drawn["false positive sectors"].get_facecolor().size == 0  # outlined only
    def seen_by(which):
        return {tuple(cands.cells[k]) for i in which for k in cands.seen_by(plan.steps[i].candidate)}

    centres = {tuple(np.round(p.vertices[:4].mean(axis=0), 6)) for p in drawn["false positive"].get_paths()}
    x, y = grid.cell_to_world(*np.array(sorted(seen_by([fp]))).T)
    assert centres == set(zip(np.round(x, 6), np.round(y, 6), strict=True))  # ... its fill the cells seen
    (tp_fill,) = [im for im in ax.images if im.get_label() == "true positive"]  # the others as one image
    assert tp_fill.get_extent() == list(grid.extent) and tp_fill.origin == "lower"
    filled = np.argwhere(np.asarray(tp_fill.get_array())[..., 3] > 0)
    assert {tuple(rc) for rc in filled} == seen_by(tp)
    r, c = grid.world_to_cell(*leak[0])
    assert (int(r), int(c)) not in {tuple(cands.cells[k]) for k in cands.seen_by(plan.steps[fp].candidate)}
    assert drawn["false positive"].get_hatch() == FALSE_POSITIVE_HATCH


@pytest.mark.parametrize("shape", ["square", "wide"])
@pytest.mark.parametrize("title", [None, "trial 1 (seed 0): 4/4 detected"])
def test_a_map_with_its_gas_colour_bar_fills_the_figure(shape, title):
    # the colour bar takes width from the map: sized as if it had the whole width, a
    # square map (outdoor) had blank bands above and below it; and a wide one (indoor)
    # left one beside it when the height held no title
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from gasbench.plots import plot_trial
    from gasbench.scenario import scenario_from_dict

    rows, cols = (20, 20) if shape == "square" else (13, 40)
    s = scenario_from_dict({"name": shape, "map": {"ascii": "\n".join(["." * cols] * rows), "cell_size_m": 1.0},
                            "sensing": {"headings": 4, "radius_m": 6.0, "fov_deg": 90.0},
                            "motion": {"start": [0.5, 0.5, 0.0]}}, where="test")
    res = plan_scenario(s)
    grid, plan = res.problem.grid, res.plan
    conf = _outcomes(len(plan.steps), positive=[0], false_positive=[], false_negative=[])
    fig = plot_trial(grid, plan, conf, np.empty((0, 2)), gas=np.full(grid.shape, 50.0), title=title)
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    drawn = fig.get_tightbbox(renderer)  # [in]: everything drawn, labels included
    width, height = fig.get_size_inches()
    assert height - drawn.height < 0.3 and width - drawn.width < 0.3, (width - drawn.width, height - drawn.height)


@pytest.mark.parametrize("title", [None, "trial 1"])
def test_the_gas_colour_bar_label_fits_a_wide_map_figure(indoor, title):
    # the one-line label ("... at leak height [ppm]") was longer than indoor's figure is
    # tall; without a title its unit fell off the top of the figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from gasbench.plots import plot_trial

    grid, plan, _ = indoor
    conf = _outcomes(len(plan.steps), positive=[0], false_positive=[], false_negative=[])
    fig = plot_trial(grid, plan, conf, np.empty((0, 2)), gas=np.full(grid.shape, 50.0), title=title)
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    label = fig.axes[-1].yaxis.label
    assert "[ppm]" in label.get_text()
    box = label.get_window_extent(renderer)
    assert 0 <= box.y0 and box.y1 <= fig.bbox.height, (box, fig.bbox)
    assert box.x1 <= fig.bbox.width, (box, fig.bbox)


def test_a_trial_figure_keeps_its_title_inside_on_the_first_draw(indoor):
    # with a gas field reaching 10² ppm and more, the colour bar's labels grow on the first
    # draw, after constrained layout has placed the map: every trial figure of `gasbench
    # run` (saved once, so drawn once) had the top of its title cut off by the figure's edge
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from gasbench.plots import plot_trial

    grid, plan, _ = indoor
    conf = _outcomes(len(plan.steps), positive=[0], false_positive=[], false_negative=[])
    gas = np.linspace(0.0, 2000.0, grid.shape[0] * grid.shape[1]).reshape(grid.shape)
    fig = plot_trial(grid, plan, conf, np.empty((0, 2)), gas=gas, wind=(0.0, 0.3), title="trial 6 (seed 5)")
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    pad = fig.get_layout_engine().get()["h_pad"] * fig.dpi  # [px] constrained layout's margin
    box = fig.axes[0].title.get_window_extent(renderer)
    assert box.y1 <= fig.bbox.height - pad / 2, (box.y1, fig.bbox.height)
