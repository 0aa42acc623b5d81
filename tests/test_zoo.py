"""The planner zoo: every planner by name, full coverage on random and real maps, compare."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gasbench.cli import main
from gasbench.compare import compare, comparison_markdown, plot_comparison
from gasbench.envs.inspection import InspectionEnv
from gasbench.errors import GasbenchError
from gasbench.pipeline import load_problem, plan_scenario
from gasbench.planners.cover import CoverStatus
from gasbench.planners.online import lawnmower_route
from gasbench.planners.zoo import ONLINE_PLANNERS, PLANNERS, planner_names, select
from gasbench.scenario import apply_overrides, load_scenario

ALL = planner_names()


def test_zoo_lists_every_planner():
    assert {"conv-spp", "exact", "greedy", "next-best-smell", "lawnmower", "random"} <= set(ALL)
    assert set(ONLINE_PLANNERS) <= set(PLANNERS)


@pytest.fixture(scope="module", params=["random-8", "random-10-s3", "random-12-s7", "random-10-s3 blind"])
def random_problem(request):
    name, _, blind = request.param.partition(" ")
    s = load_scenario(name)
    if blind:  # a blind zone: no configuration sees its own cell
        s = apply_overrides(s, {"sensing.min_range_m": 1.0})
        assert s.geometry().min_range_cells == 1.0
    return load_problem(s)


@pytest.mark.parametrize("name", ALL)
def test_every_planner_covers_random_maps(random_problem, name):
    opts = {"time_limit": 20.0} if name == "exact" else {}
    cover = select(random_problem, name, **opts)
    assert cover.planner == name
    assert random_problem.cands.covers_all(cover.selected)
    assert np.array_equal(cover.selected, np.unique(cover.selected))
    assert cover.objective == pytest.approx(random_problem.cost[cover.selected].sum())
    assert cover.lower_bound <= cover.objective + 1e-9
    if name in ONLINE_PLANNERS:
        assert cover.status == CoverStatus.FEASIBLE
        order = cover.info["order"]
        assert sorted(order) == cover.selected.tolist()


@pytest.fixture(scope="module")
def depot(shared_maps):
    base = load_scenario("default")
    s = apply_overrides(base, {"name": "depot", "map.ros": str(shared_maps / "depot.yaml"),
                               "map.unreachable": "exclude", "map.cell_size_m": 0.5})
    with pytest.warns(UserWarning, match="unreachable"):
        return s, load_problem(s)


@pytest.mark.parametrize("name", ALL)
def test_every_planner_covers_a_real_map(depot, name):
    _, problem = depot
    assert problem.grid.cell_size == 0.5 and problem.grid.n_free > 1000
    opts = {"time_limit": 3.0} if name == "exact" else {}
    cover = select(problem, name, **opts)
    assert cover.planner == name
    assert problem.cands.covers_all(cover.selected)


@pytest.mark.parametrize("name", ONLINE_PLANNERS)
def test_online_order_replays_in_the_env(name):
    problem = load_problem(load_scenario("random-10-s1"))
    cover = select(problem, name)
    env = InspectionEnv(problem=problem)
    env.reset(seed=0)
    ret, term = 0.0, False
    for c in cover.info["order"]:
        assert not term
        _, r, term, _, info = env.step(c)
        assert not info["masked"]
        ret += r
    assert term
    assert -ret == pytest.approx(cover.info["online_mission_time_s"])


def test_online_planners_are_deterministic_and_random_uses_its_seed():
    problem = load_problem(load_scenario("random-12-s2"))
    for name in ONLINE_PLANNERS:
        assert select(problem, name).info["order"] == select(problem, name).info["order"]
    orders = {tuple(select(problem, "random", seed=s).info["order"]) for s in range(4)}
    assert len(orders) > 1
    # next-best-smell with the gain weight only is the greedy "most new cells" rule
    nbs = select(problem, "next-best-smell", weights={"travel": 0.0, "gain": 1.0, "sensing": 0.0})
    first = nbs.info["order"][0]
    assert np.diff(problem.cands.VT.indptr)[first] == np.diff(problem.cands.VT.indptr).max()
    # with the travel weight only it is nearest-first, ties going to the lowest index
    nearest = select(problem, "next-best-smell", weights={"travel": 1.0, "gain": 0.0, "sensing": 0.0})
    env = InspectionEnv(problem=problem, sim=False)
    _, info = env.reset(seed=0)
    ties = 0
    for chosen in nearest.info["order"]:
        cand = np.flatnonzero(info["action_mask"])
        travel = env.travel_times()[cand]
        best = cand[travel == travel.min()]
        ties += best.size > 1
        assert chosen == best[0]
        _, _, _, _, info = env.step(chosen)
    env.close()
    assert ties > 0  # the tie-break was exercised


def test_lawnmower_route_is_a_boustrophedon():
    problem = load_problem(load_scenario("random-12"))  # r = 15 cells: one lane, one stop
    H = problem.graph.n_headings
    route = lawnmower_route(problem, lane_spacing_m=4.0, stop_spacing_m=4.0)
    assert len(route) % H == 0
    stops = [problem.graph.pose(c)[:2] for c in route[::H]]
    rows = [r for r, _ in stops]
    assert rows == sorted(rows) and set(rows) <= {2, 6, 10}
    lane0 = [c for r, c in stops if r == rows[0]]
    lane1 = [c for r, c in stops if r != rows[0] and r == sorted(set(rows))[1]]
    assert lane0 == sorted(lane0) and lane1 == sorted(lane1, reverse=True)
    for k in range(0, len(route), H):  # every heading at each stop, from the lane's direction
        lane = sorted(set(rows)).index(problem.graph.pose(route[k])[0])
        first = 0 if lane % 2 == 0 else H // 2  # east on even lanes, west on odd ones
        assert [c % H for c in route[k:k + H]] == [(first + j) % H for j in range(H)]  # counter-clockwise
    # each spacing does what it says: 4 m lanes are rows 2, 6, 10; stops 4 m apart are more
    # than stops 12 m apart on the same lanes
    def stops(lane, stop):
        return [problem.graph.pose(c)[:2] for c in lawnmower_route(problem, lane, stop)[::H]]

    assert {r for r, _ in stops(4.0, 4.0)} == {2, 6, 10} and len({r for r, _ in stops(12.0, 4.0)}) == 1
    assert len(stops(4.0, 4.0)) > len(stops(4.0, 12.0))
    # and the planner passes them on
    wide = select(problem, "lawnmower", lane_spacing_m=4.0, stop_spacing_m=12.0)
    assert wide.info["order"] != select(problem, "lawnmower", lane_spacing_m=4.0, stop_spacing_m=4.0).info["order"]


def test_lawnmower_route_on_a_tall_map_runs_along_the_columns():
    from gasbench.scenario import scenario_from_dict

    tall = "\n".join(["#######", *["#.....#"] * 12, "#######"])  # 12 x 5 free cells
    s = scenario_from_dict({"name": "tall", "map": {"ascii": tall, "cell_size_m": 1.0},
                            "sensing": {"headings": 4, "radius_m": 4.0, "fov_deg": 90.0},
                            "motion": {"start": [1.5, 1.5, 0.0]}}, where="test")
    problem = load_problem(s)
    H = problem.graph.n_headings
    route = lawnmower_route(problem, lane_spacing_m=2.0, stop_spacing_m=4.0)
    # column lanes 1, 3, 5, north (up the rows) first; stops 4 m apart, the first half a
    # spacing in, like the lanes
    assert [problem.graph.pose(c)[:2] for c in route[::H]] == [
        (2, 1), (6, 1), (10, 1), (10, 3), (6, 3), (2, 3), (2, 5), (6, 5), (10, 5)]
    north, south = H // 4, 3 * H // 4  # scans start in the lane's direction, counter-clockwise
    for k, first in zip(range(0, len(route), H), [north] * 3 + [south] * 3 + [north] * 3, strict=True):
        assert [c % H for c in route[k:k + H]] == [(first + j) % H for j in range(H)]


def test_exact_counts_its_conv_spp_warm_start_in_its_time(monkeypatch):
    import gasbench.planners.zoo as zoo

    problem = load_problem(load_scenario("random-8"))
    cover = select(problem, "exact", time_limit=20.0)
    assert cover.timings["warm_start"] > 0
    assert cover.timings["total"] > cover.timings["warm_start"]
    given = select(problem, "exact", time_limit=20.0, warm_start=cover.selected)
    assert "warm_start" not in given.timings
    # the exact ILP starts from conv-SPP's cover, or from the caller's (spied, not timed:
    # an exact cover that finishes is the same either way)
    starts = []
    real = zoo.plan_cover

    def spy(V, cost, planner, **kw):
        if planner == zoo.CoverPlanner.EXACT:
            starts.append(None if kw.get("warm_start") is None else np.asarray(kw["warm_start"]).tolist())
        return real(V, cost, planner, **kw)

    monkeypatch.setattr(zoo, "plan_cover", spy)
    conv_spp = select(problem, "conv-spp")
    select(problem, "exact", time_limit=20.0)
    select(problem, "exact", time_limit=20.0, warm_start=np.array([0, 1, 2]))
    assert starts == [conv_spp.selected.tolist(), [0, 1, 2]]
    # stopped at its limit, exact keeps a cover no dearer than its start
    problem = load_problem(load_scenario("random-26"))
    stopped = select(problem, "exact", time_limit=0.01)
    conv_spp = select(problem, "conv-spp")
    assert stopped.status != CoverStatus.TIME_LIMIT or stopped.objective <= conv_spp.objective


def test_bad_planner_input():
    problem = load_problem(load_scenario("random-8"))
    with pytest.raises(GasbenchError, match="did you mean 'lawnmower'"):
        select(problem, "lawnmover")
    with pytest.raises(GasbenchError, match="unknown option"):
        select(problem, "random", sed=3)
    for bad in ("x", -1, True):
        with pytest.raises(GasbenchError, match="random: seed must be a whole number >= 0"):
            select(problem, "random", seed=bad)
    for bad in ([], 0, "heavy"):  # not a mapping: refused, not silently the defaults
        with pytest.raises(GasbenchError, match="weights must be a dict"):
            select(problem, "next-best-smell", weights=bad)
    for key, bad in (("lane_spacing_m", "x"), ("stop_spacing_m", True)):
        with pytest.raises(GasbenchError, match=f"lawnmower: {key} must be a number of metres"):
            select(problem, "lawnmower", **{key: bad})
    with pytest.raises(GasbenchError, match="weights"):
        select(problem, "next-best-smell", weights={"time": 1.0})
    with pytest.raises(GasbenchError, match="spacing"):
        select(problem, "lawnmower", lane_spacing_m=0.0)
    for bad in (float("nan"), float("inf"), -1.0):
        with pytest.raises(GasbenchError, match="weights must be finite"):
            select(problem, "next-best-smell", weights={"travel": bad})
    with pytest.raises(GasbenchError, match="of a finite sum"):  # each finite, their utilities not
        select(problem, "next-best-smell", weights={"travel": 1e308, "gain": 1e308, "sensing": 1e308})
    with pytest.raises(GasbenchError, match="weights must be numbers"):
        select(problem, "next-best-smell", weights={"gain": "lots"})
    with pytest.raises(GasbenchError, match="spacing must be finite"):
        select(problem, "lawnmower", lane_spacing_m=float("inf"))


@pytest.mark.parametrize("name", ONLINE_PLANNERS)
def test_cli_plan_with_online_planner(tmp_path, name, capsys):
    assert main(["plan", "random-10", "--planner", name, "--out", str(tmp_path / name)]) == 0
    assert (tmp_path / name / "plan.json").exists()
    assert name in capsys.readouterr().out


def test_compare_library_and_table():
    s = load_scenario("random-10")
    res = compare(s, ["conv-spp", "greedy", "next-best-smell", "lawnmower", "random"], trials=2)
    t = res.table
    assert t["planner"].tolist() == ["conv-spp", "greedy", "next-best-smell", "lawnmower", "random"]
    assert (t["status"] == "ok").all() and (t["coverage"] == 1.0).all()
    assert t["online_mission_time_s"].isna().tolist() == [True, True, False, False, False]
    # every planner met the same leaks: the same trial seeds, hence the same wind and sources
    drawn = ["seed", "sources", "wind_speed_m_s", "wind_direction_deg", "stability"]
    per = res.trials.groupby("planner")[drawn].apply(lambda f: tuple(map(tuple, f.to_numpy())))
    assert len(per) == 5 and len(set(per)) == 1
    assert res.seeds == (0, 1)
    conv = plan_scenario(s, planner="conv-spp").plan
    assert t.loc[0, "mission_time_s"] == pytest.approx(conv.mission_time_s)
    # each column is what the trials and plans say
    sums = res.trials.groupby("planner")[["sources", "detected", "false_positives", "false_negatives"]].sum()
    for _, r in t.iterrows():
        got = sums.loc[r["planner"]]
        assert (r["sources"], r["detected"], r["false_positives"], r["false_negatives"]) == tuple(got)
        assert r["detection_rate"] == got["detected"] / got["sources"] and r["trials"] == 2
        assert r["planning_time_s"] > 0 and res.plans[r["planner"]].tour_method == "improved"
    md = comparison_markdown(t)
    assert md.count("\n") == 6 and "| conv-spp |" in md
    r = t.iloc[1]
    assert (f"| {int(r['detected'])}/{int(r['sources'])} ({100 * r['detection_rate']:.0f}%) "
            f"| {int(r['false_positives'])} | {int(r['false_negatives'])} |") in md
    fig = plot_comparison(t)
    assert len(fig.axes) == 5
    assert compare(s, ["greedy"], trials=1, tour="rnn").plans["greedy"].tour_method == "rnn"


def test_compare_marks_an_exact_cover_stopped_at_its_limit():
    t = compare(load_scenario("random-26"), ["exact"], trials=1, time_limit=0.5).table
    assert t.loc[0, "cover_status"] == "time_limit"
    assert f"| exact | {int(t.loc[0, 'configurations'])} (time limit) |" in comparison_markdown(t)


def test_comparison_figure_marks_an_exact_cover_stopped_at_its_limit():
    """As the table's "(time limit)": the configurations bar of a cover stopped at its
    time limit is hatched and labelled "N*", and a legend says what the star means."""
    t = pd.DataFrame({"planner": ["conv-spp", "exact"], "status": ["ok", "ok"], "configurations": [25, 24],
                      "mission_time_s": [1148.0, 1158.0], "online_mission_time_s": [np.nan, np.nan],
                      "planning_time_s": [0.9, 61.0], "detection_rate": [1.0, 1.0], "false_positives": [7, 7],
                      "false_negatives": [3, 2], "cover_status": ["feasible", "time_limit"]})

    def configurations_panel(table):
        ax = plot_comparison(table).axes[0]
        hatches = [p.get_hatch() for p in ax.patches]
        texts = [c.get_text() for c in ax.texts]
        legend = ax.get_legend()
        return hatches, texts, [x.get_text() for x in legend.get_texts()] if legend else []

    hatches, texts, legend = configurations_panel(t)
    assert hatches == [None, "///"] and texts == ["25", "24*"]
    assert len(legend) == 1 and legend[0].startswith("* stopped at its time limit")
    # an optimal exact cover (or a table without the column) is drawn like any other
    for plain in (t.assign(cover_status=["feasible", "optimal"]), t.drop(columns="cover_status")):
        assert configurations_panel(plain) == ([None, None], ["25", "24"], [])


def test_comparison_figure_draws_an_online_order_as_an_outline_behind_its_toured_bar():
    """The mission-time panel: an online planner's own order is a dashed outline of its
    height behind the toured bar, and the bars' labels sit on white, so the outline's top
    does not run through them."""
    t = pd.DataFrame({"planner": ["conv-spp", "next-best-smell"], "status": ["ok", "ok"],
                      "configurations": [38, 44], "mission_time_s": [1810.0, 2036.0],
                      "online_mission_time_s": [np.nan, 2100.0], "planning_time_s": [13.0, 0.3],
                      "detection_rate": [1.0, 1.0], "false_positives": [3, 12], "false_negatives": [0, 1]})
    ax = plot_comparison(t).axes[1]
    outlines = [p for p in ax.patches if p.get_linestyle() == "--"]
    assert [round(p.get_height(), 6) for p in outlines if p.get_height() > 0] == [35.0]
    assert all(p.get_facecolor()[3] == 0 for p in outlines)  # hollow
    assert [c.get_text() for c in ax.texts] == ["30.2", "33.9"]
    assert all(c.get_bbox_patch() is not None for c in ax.texts)
    assert [x.get_text() for x in ax.get_legend().get_texts()] == ["in its own online order"]


def _random_planner_raises(monkeypatch, exc: Exception) -> None:
    """Planning with ``random`` raises ``exc``; every other planner plans as usual."""
    import gasbench.pipeline as pipeline

    real = pipeline.plan_scenario

    def plan_or_raise(scenario, planner, **kw):
        if planner == "random":
            raise exc
        return real(scenario, planner=planner, **kw)

    monkeypatch.setattr(pipeline, "plan_scenario", plan_or_raise)


def test_compare_keeps_going_when_a_planner_crashes(monkeypatch):
    """A planner's bug (not a GasbenchError) is that planner's error row, naming the
    exception; the others still run."""
    _random_planner_raises(monkeypatch, RuntimeError("index out of range"))
    t = compare(load_scenario("random-8"), ["random", "greedy"], trials=1).table
    assert t["status"].tolist() == ["error", "ok"]
    assert t.loc[0, "error"] == "RuntimeError: index out of range"


def test_compare_keeps_going_when_a_planner_fails(monkeypatch):
    _random_planner_raises(monkeypatch, GasbenchError("no plan today"))
    res = compare(load_scenario("random-8"), ["greedy", "random"], trials=1)
    t = res.table
    assert t["status"].tolist() == ["ok", "error"] and t.loc[1, "error"] == "no plan today"
    md = comparison_markdown(t)  # the failed row's NaNs turn the count columns to floats
    greedy_row = next(line for line in md.splitlines() if line.startswith("| greedy |"))
    n_src, n_fp, n_fn = (int(t.loc[0, k]) for k in ("sources", "false_positives", "false_negatives"))
    assert f"{int(t.loc[0, 'detected'])}/{n_src} (" in greedy_row
    assert greedy_row.endswith(f"| {n_fp} | {n_fn} |")
    assert "| random | failed: no plan today |" in md
    assert len(plot_comparison(t).axes) == 5


def test_cli_compare(tmp_path, capsys):
    out = tmp_path / "cmp"
    rc = main(["compare", "random-8", "--planners", "conv-spp,random", "lawnmower", "--trials", "1",
               "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "| lawnmower |" in text
    for f in ("comparison.md", "comparison.csv", "trials.csv", "comparison.png", "run.json"):
        assert (out / f).exists()
    table = pd.read_csv(out / "comparison.csv")
    assert table["planner"].tolist() == ["conv-spp", "random", "lawnmower"]
    assert "Comparison (random-8, 1 trial, seeds 0..0)" in text  # not "1 trials"
    assert (out / "comparison.md").read_text().startswith("# random-8: 3 planners, 1 trial (seeds 0..0)")


def test_comparison_planning_times_leave_room_for_their_labels():
    """The planning-time panel's value labels sit inside the axes: above the slowest
    planner's marker and beside the outer planners' (they used to run over the frame)."""
    t = pd.DataFrame({"planner": ["conv-spp", "greedy"], "status": ["ok", "ok"], "configurations": [31, 38],
                      "mission_time_s": [1620.0, 1840.0], "online_mission_time_s": [np.nan, np.nan],
                      "planning_time_s": [0.61, 0.12], "detection_rate": [1.0, 1.0],
                      "false_positives": [6, 8], "false_negatives": [0, 0]})
    fig = plot_comparison(t)
    fig.canvas.draw()
    ax = fig.axes[2]
    frame = ax.get_window_extent()
    texts = [c for c in ax.get_children() if hasattr(c, "get_text") and c.get_text() in ("0.61", "0.12")]
    assert len(texts) == 2
    for text in texts:
        box = text.get_window_extent()
        assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1, text


def test_cli_compare_bad_input(tmp_path, capsys):
    assert main(["compare", "random-8", "--planners", "conv-sp", "--out", str(tmp_path / "a")]) == 2
    assert "did you mean 'conv-spp'" in capsys.readouterr().err
    assert main(["compare", "random-8", "--trials", "0", "--out", str(tmp_path / "b")]) == 2
    assert main(["compare", "random-8", "--seed", "-1", "--out", str(tmp_path / "d")]) == 2
    assert "--seed must be >= 0, got -1" in capsys.readouterr().err
    assert main(["compare", "random-8", "--workers", "0", "--out", str(tmp_path / "e")]) == 2
    assert "--workers must be >= 1, got 0" in capsys.readouterr().err
    assert not any((tmp_path / d).exists() for d in "abde")  # refused before any folder is made
    assert main(["compare", "nowhere", "--out", str(tmp_path / "c")]) == 2
    assert "unknown scenario" in capsys.readouterr().err


def test_compare_refuses_leaks_no_trial_can_place_before_planning(monkeypatch):
    import gasbench.pipeline as pipeline

    def no_planning(*args, **kwargs):
        raise AssertionError("planned before the leak check")

    monkeypatch.setattr(pipeline, "plan_scenario", no_planning)
    s = apply_overrides(load_scenario("random-8"), {"gas.sources.min_spacing_m": 100.0})
    with pytest.raises(GasbenchError, match=r"no trial can place its leaks: .*only 1 of gas\.sources\.count = 2"):
        compare(s, ["greedy", "random"], trials=2)


def test_compare_reports_the_coverage_of_the_plan(monkeypatch):
    """A plan that misses cells shows it in the coverage column (every shipped planner
    covers all free cells, so the column is 1.0 in practice)."""
    import dataclasses

    import gasbench.pipeline as pipeline

    real = pipeline.plan_scenario
    short = {}

    def plan_without_last_step(scenario, planner, **kw):
        res = real(scenario, planner=planner, **kw)
        short["plan"] = dataclasses.replace(res.plan, steps=res.plan.steps[:-1])
        return dataclasses.replace(res, plan=short["plan"])

    monkeypatch.setattr(pipeline, "plan_scenario", plan_without_last_step)
    s = load_scenario("random-10")
    t = compare(s, ["greedy"], trials=1).table
    cands = load_problem(s).cands
    expected = 1.0 - cands.uncovered(short["plan"].candidates).size / cands.n_free
    assert 0.0 < expected < 1.0 and t.loc[0, "coverage"] == pytest.approx(expected)


# -- planners of one's own ------------------------------------------------------------------

@pytest.fixture
def own_planners():
    """Registers planners for one test only."""
    from gasbench.planners import zoo

    before = dict(zoo.PLANNERS)
    yield zoo.register_planner
    zoo.PLANNERS.clear()
    zoo.PLANNERS.update(before)


def _cover_of(selected, name="mine"):
    from gasbench.planners.cover import Cover

    def planner(problem, **opts):
        sel = np.asarray(selected(problem) if callable(selected) else selected)
        return Cover(sel, 0.0, 0.0, CoverStatus.FEASIBLE, name, info=dict(opts))

    return planner


def test_a_registered_planner_plans_through_the_pipeline_and_the_cli(own_planners, tmp_path, capsys):
    greedy = select(load_problem(load_scenario("random-8")), "greedy").selected
    own_planners("my-greedy", _cover_of(greedy[::-1].copy()))  # unsorted: select sorts it
    assert "my-greedy" in planner_names()
    res = plan_scenario(load_scenario("random-8"), planner="my-greedy", cover_options={"k": 1})
    assert res.cover.selected.tolist() == sorted(greedy.tolist()) and res.cover.info == {"k": 1}
    assert main(["plan", "random-8", "--planner", "my-greedy", "--out", str(tmp_path / "p")]) == 0
    assert "[my-greedy, feasible]" in capsys.readouterr().out  # the name it was registered under
    assert res.cover.planner == res.plan.planner == "my-greedy"
    # a planner that wraps another is named after itself, not the one it wraps
    own_planners("my-wrapper", lambda problem: select(problem, "greedy"))
    assert plan_scenario(load_scenario("random-8"), planner="my-wrapper").plan.planner == "my-wrapper"


def test_register_planner_refuses_bad_names_and_built_ins(own_planners):
    for bad in ("", "my planner", "-x", 3):
        with pytest.raises(GasbenchError, match="planner name"):
            own_planners(bad, _cover_of([0]))
    with pytest.raises(GasbenchError, match="built in"):
        own_planners("greedy", _cover_of([0]), replace=True)
    with pytest.raises(GasbenchError, match="not callable"):
        own_planners("mine", "greedy")
    own_planners("mine", _cover_of([0]))
    with pytest.raises(GasbenchError, match="already registered"):
        own_planners("mine", _cover_of([1]))
    own_planners("mine", _cover_of([1]), replace=True)


@pytest.mark.parametrize(("selected", "message"), [
    (np.array([0]), "free cells unseen"),
    (np.zeros(0, dtype=np.int64), "0 configuration"),
    (lambda p: np.concatenate([select(p, "greedy").selected, [0, 0]]), r"more than once"),
    (np.array([-1]), "no candidate index"),
    (lambda p: np.array([p.cands.n]), "no candidate index"),
    (np.array([0.0, 1.0]), "integer candidate indices"),
    (np.array([[0, 1]]), "1-d array"),
])
def test_select_checks_the_cover_a_planner_returns(own_planners, random_problem, selected, message):
    own_planners("mine", _cover_of(selected))
    with pytest.raises(GasbenchError, match=message):
        select(random_problem, "mine")


def test_select_refuses_what_is_no_cover(own_planners, random_problem):
    own_planners("mine", lambda problem: problem.cands.V.shape)
    with pytest.raises(GasbenchError, match="returned tuple; expected"):
        select(random_problem, "mine")


def test_the_readme_planner_example_plans(own_planners):
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?register_planner.*?)```", readme, re.S)
    assert code, "README.md has no planner example"
    exec(compile(code.group(1), "README.md", "exec"), {"__name__": "readme_example"})
    problem = load_problem(load_scenario("random-8"))
    cover = select(problem, "widest-first")
    assert problem.cands.covers_all(cover.selected) and cover.planner == "widest-first"


PLUGIN = '''
import numpy as np
from gasbench.planners.cover import Cover, CoverStatus


def widest(problem, **options):
    """Largest sector first, each that sees a new cell."""
    VT = problem.cands.VT
    seen, chosen = np.zeros(problem.cands.n_free, dtype=bool), []
    for c in np.argsort(-np.diff(VT.indptr), kind="stable"):
        cells = VT.indices[VT.indptr[c]:VT.indptr[c + 1]]
        if not seen[cells].all():
            seen[cells] = True
            chosen.append(c)
    sel = np.sort(np.array(chosen, dtype=np.int64))
    return Cover(sel, float(problem.cost[sel].sum()), 0.0, CoverStatus.FEASIBLE, "widest")
'''


def test_a_plugin_planner_from_a_file_plans_runs_and_sweeps_in_worker_processes(tmp_path, monkeypatch, capsys):
    """--planner FILE.py:FUNCTION needs no wrapper script: the CLI imports it, and so do
    the sweep's spawned workers, from the name the tasks carry."""
    import json

    import gasbench.planners.zoo as zoo
    from gasbench.sweep import load_spec

    monkeypatch.setattr(zoo, "PLANNERS", dict(zoo.PLANNERS))  # the plug-in is registered in this test only
    (tmp_path / "plug.py").write_text(PLUGIN)
    monkeypatch.chdir(tmp_path)
    name = "plug.py:widest"
    assert main(["plan", "random-8", "--planner", name, "--out", "p"]) == 0
    plan = json.loads((tmp_path / "p" / "plan.json").read_text())
    assert plan["planner"] == name
    spec = tmp_path / "s.yaml"
    spec.write_text("name: plug\nkind: plan\nscenarios: [random-6, random-8]\nplanners: [greedy, 'plug.py:widest']\n")
    assert load_spec(spec).planners == ("greedy", name)
    assert main(["sweep", str(spec), "--out", "sw", "--workers", "2"]) == 0
    assert main(["report", "sw"]) == 0
    results = pd.read_csv(tmp_path / "sw" / "results.csv")
    assert sorted(results["planner"]) == sorted(["greedy", "greedy", name, name])
    assert (results["status"] == "ok").all()


def test_a_plugin_planner_from_a_module_and_its_errors(tmp_path, monkeypatch):
    import gasbench.planners.zoo as zoo
    from gasbench.planners.zoo import planner

    monkeypatch.setattr(zoo, "PLANNERS", dict(zoo.PLANNERS))  # the plug-in is registered in this test only
    (tmp_path / "my_planners.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    res = plan_scenario(load_scenario("random-8"), planner="my_planners:widest")
    assert res.cover.planner == "my_planners:widest" and res.problem.cands.covers_all(res.cover.selected)
    monkeypatch.chdir(tmp_path)
    for name, says in (("nowhere.py:widest", "file not found"),
                       ("my_planners:nothing", "has no function 'nothing'"),
                       ("no_such_module_x:widest", "cannot import 'no_such_module_x'"),
                       ("greedyy", "did you mean 'greedy'"),
                       ("my_planners:", "or a plug-in MODULE:FUNCTION")):
        with pytest.raises(GasbenchError, match=says):
            planner(name)
    (tmp_path / "broken.py").write_text("raise RuntimeError('oops')\n")
    with pytest.raises(GasbenchError, match=r"broken.py failed to import \(RuntimeError: oops\)"):
        planner("broken.py:widest")
    assert main(["compare", "random-8", "--planners", "greedy", "nowhere.py:f", "--out", "c"]) == 2
