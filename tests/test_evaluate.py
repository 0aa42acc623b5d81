"""Plan execution in the simulator, source placement, scoring, and `gasbench run`."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest
from conftest import rooms_scenario

from gasbench.cli import main
from gasbench.errors import GasbenchError
from gasbench.evaluate import (
    coverage_of_sources,
    draw_sources,
    field_of,
    idle_pipes,
    placement_cells,
    run_trial,
    score,
    sensor_of,
    world_of,
)
from gasbench.gas import PlumeField, Source, Wind
from gasbench.pipeline import plan_scenario
from gasbench.scenario import apply_overrides, load_scenario
from gasbench.sim.execute import execute


@pytest.fixture(scope="module")
def rooms():
    s = rooms_scenario()
    res = plan_scenario(s)
    return s, res


def test_execution_follows_the_plan(rooms):
    s, res = rooms
    with world_of(s, res.problem.grid) as world:
        field = PlumeField([Source(3.5, 2.5, 0.5, 0.3)], Wind(0.3, 0.0), "B", sigma0=0.3)
        a = execute(res.plan, world, field, sensor_of(s), np.random.default_rng(1), math.radians(2))
        b = execute(res.plan, world, field, sensor_of(s), np.random.default_rng(1), math.radians(2))
    assert a.mission_time_s == pytest.approx(res.plan.mission_time_s)
    # each configuration's sweep starts on arrival and its beams spread over the sensing time
    ts = res.plan.sensing["sensing_time_s"]
    assert a.configurations["arrival_s"].to_numpy() == pytest.approx([st.arrival_s for st in res.plan.steps])
    for i, arrival in enumerate(a.configurations["arrival_s"]):
        times = a.beams["time_s"][a.beams["step"] == i]
        assert times.min() == pytest.approx(arrival) and times.max() == pytest.approx(arrival + ts)
    assert a.configurations["step"].tolist() == list(range(len(res.plan.steps)))
    assert (a.configurations["n_beams"] == 46).all()  # 90° at 2° steps, both edges
    assert np.array_equal(a.beams["reading"], b.beams["reading"])
    # the trajectory visits every configuration pose, at its arrival time
    for step, (_, row) in zip(res.plan.steps, a.configurations.iterrows(), strict=True):
        hit = np.flatnonzero(np.isclose(a.trajectory[:, 0], row["arrival_s"]))
        assert np.allclose(a.trajectory[hit[-1], 1:3], [step.x, step.y])
    # a configuration's first positive is its earliest beam above the threshold
    positive = s.sensor.threshold_ppm_m < a.beams["reading"]
    assert positive.any() and (~positive).any()
    for i, first in enumerate(a.configurations["first_positive_s"]):
        times = a.beams["time_s"][(a.beams["step"] == i) & positive]
        assert (math.isnan(first) and times.size == 0) or (times.size and first == times.min() < times.max())
    # where PyBullet put the sensor: each sweep's beams leave from the plan's pose and fan
    # out over yaw ± fov/2 (a mirrored yaw or an offset pose fails here)
    b = a.beams_frame()
    assert {step.yaw for step in res.plan.steps} != {0.0}
    half = res.plan.sensing["fov_rad"] / 2
    for i, step in enumerate(res.plan.steps):
        mine = b[b["step"] == i]
        assert np.allclose(mine[["origin_x", "origin_y"]], [step.x, step.y], atol=1e-6)
        azimuth = np.arctan2(mine["end_y"] - mine["origin_y"], mine["end_x"] - mine["origin_x"])
        off = np.angle(np.exp(1j * (azimuth - step.yaw)))
        assert off.min() == pytest.approx(-half, abs=1e-6) and off.max() == pytest.approx(half, abs=1e-6)


def test_a_plan_runs_only_on_the_grid_it_was_made_on(rooms):
    import dataclasses

    s, res = rooms
    grid = res.problem.grid
    field = PlumeField([Source(3.5, 2.5, 0.5, 0.3)], Wind(0.3, 0.0), "B", sigma0=0.3)
    moved = dataclasses.replace(grid, origin=(grid.origin[0] + 100.0, grid.origin[1]))
    blocked = grid.occupied.copy()
    free = np.argwhere(grid.free)
    blocked[tuple(free[len(free) // 2])] = True  # one more obstacle: same shape and cell size
    other = dataclasses.replace(grid, occupied=blocked)
    for g in (moved, other):
        with world_of(s, g) as world, pytest.raises(GasbenchError, match="plan was made on grid"):
            execute(res.plan, world, field, sensor_of(s), np.random.default_rng(1), math.radians(2))


def test_a_failing_set_up_closes_its_world(rooms, monkeypatch):
    import pybullet

    import gasbench.evaluate as ev

    def connected() -> int:
        return sum(pybullet.getConnectionInfo(physicsClientId=i)["isConnected"] for i in range(32))

    def no_cells(*args):
        raise GasbenchError("no cells")

    s, res = rooms
    monkeypatch.setattr(ev, "placement_cells", no_cells)
    before = connected()
    for _ in range(3):  # a sweep worker calls it again and again
        with pytest.raises(GasbenchError, match="no cells"):
            ev.run_trials(s, res.plan, res.problem.grid, res.problem.cands, [0])
    assert connected() == before


def test_source_in_sector_reads_positive_and_behind_a_wall_background(rooms):
    s, res = rooms
    grid = res.problem.grid
    sensor = sensor_of(s)
    step0 = res.plan.steps[0]
    # a leak 2 m in front of the first configuration, wind blowing along the beam
    ahead = (step0.x + 2 * math.cos(step0.yaw), step0.y + 2 * math.sin(step0.yaw))
    with world_of(s, grid) as world:
        field = PlumeField([Source(*ahead, 0.5, 0.3)], Wind(0.3, step0.yaw), "B", sigma0=0.3, occlusion=grid)
        ex = execute(res.plan, world, field, sensor, np.random.default_rng(0), math.radians(2))
        assert ex.configurations["max_reading"].iloc[0] > s.sensor.threshold_ppm_m
        # a leak just east of the wall stub (x 5-6 m, y 1-4 m), the wind blowing west into it:
        # every point west of the stub (x <= 5 m) is hidden from the leak, so beams there read
        # background, where without the wall the plume crosses them
        leak = [Source(6.5, 2.5, 0.5, 0.3)]
        behind = PlumeField(leak, Wind(0.3, math.pi), "B", sigma0=0.3, occlusion=grid)
        ex2 = execute(res.plan, world, behind, sensor, np.random.default_rng(0), math.radians(2))
        no_wall = PlumeField(leak, Wind(0.3, math.pi), "B", sigma0=0.3)
        ex3 = execute(res.plan, world, no_wall, sensor, np.random.default_rng(0), math.radians(2))
    ends = (ex2.beams["origin"], ex2.beams["end"])
    shadow = np.logical_and.reduce([e[:, 0] <= 5.0 + 1e-6 for e in ends])
    assert shadow.sum() >= 10
    assert np.allclose(ex2.beams["integral"][shadow], 0.0, atol=1e-6)
    assert ex3.beams["integral"][shadow].max() > s.sensor.threshold_ppm_m


def test_placement_policies(rooms):
    s, res = rooms
    grid = res.problem.grid
    pts = placement_cells(s, grid)
    r, c = grid.world_to_cell(pts[:, 0], pts[:, 1])
    occ = np.pad(grid.occupied, 1)
    assert (occ[r, c + 1] | occ[r + 2, c + 1] | occ[r + 1, c] | occ[r + 1, c + 2]).all()
    uni = placement_cells(apply_overrides(s, {"gas.sources.placement": "uniform"}), grid)
    assert len(uni) == grid.n_free > len(pts)
    many = apply_overrides(s, {"gas.sources.count": 3, "gas.sources.min_spacing_m": 3.0})
    src = draw_sources(many, grid, np.random.default_rng(0))
    xy = np.array([[q.x, q.y] for q in src])
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(3) * 99
    assert d.min() >= 3.0
    with pytest.raises(GasbenchError, match=r"only .* sources fit"):
        draw_sources(apply_overrides(s, {"gas.sources.count": 30, "gas.sources.min_spacing_m": 4.0}), grid,
                     np.random.default_rng(0))


def test_indoor_pipes_only_places_on_pipes():
    s = load_scenario("indoor")
    grid = s.load_grid()
    pts = placement_cells(s, grid)
    pipes = [np.asarray(p) for p in s.load_pipes()]
    def dist_to_pipes(q):
        best = np.inf
        for run in pipes:
            for a, b in itertools.pairwise(run):
                t = np.clip(np.dot(q - a, b - a) / np.dot(b - a, b - a), 0, 1)
                best = min(best, np.linalg.norm(q - (a + t * (b - a))))
        return best
    assert len(pts) > 100 and max(dist_to_pipes(q) for q in pts[::25]) < 1e-6


def test_pipe_leaks_belong_to_one_cell():
    # every placement point lies inside one cell: a point on a cell edge would have its
    # cell (coverage, wall) settled by rounding, and a quarter of them used to be on one
    s = load_scenario("indoor")
    grid = s.load_grid()
    pts = placement_cells(s, grid)
    u = (pts - np.asarray(grid.origin)) / grid.cell_size
    assert len(pts) > 600 and (np.abs(u - np.round(u)) > 0.1).all()


def test_a_pipe_on_a_wall_face_keeps_its_leaks_on_the_free_side(tmp_path):
    # runs drawn on the faces of the top and right walls of ROOMS: the edges between
    # free and occupied cells, where world_to_cell gives the occupied side
    (tmp_path / "pipes.yaml").write_text("pipes:\n  - [[1.0, 6.0], [9.0, 6.0]]\n  - [[9.0, 1.0], [9.0, 6.0]]\n")
    s = rooms_scenario(**{"map.pipes": str(tmp_path / "pipes.yaml"), "gas.sources.pipes_only": True})
    grid = s.load_grid()
    pts = placement_cells(s, grid)
    assert len(pts) == 32 + 20  # every quarter metre of both runs
    r, c = grid.world_to_cell(pts[:, 0], pts[:, 1])
    assert grid.free[r, c].all()
    on_top = np.isclose(pts[:, 1], 6.0 - 1e-3)
    assert on_top.sum() == 32 and np.isclose(pts[~on_top, 0], 9.0 - 1e-3).all()


def test_points_on_cell_edges_move_into_an_allowed_cell():
    from gasbench.evaluate import EDGE_NUDGE_M, _off_edges
    from gasbench.grid import from_ascii

    grid = from_ascii("..\n..", cell_size=1.0)  # cells (row, col) (0, 0) .. (1, 1), origin (0, 0)
    e = EDGE_NUDGE_M
    every = np.ones(grid.shape, dtype=bool)
    only_00 = np.zeros(grid.shape, dtype=bool)
    only_00[0, 0] = True
    edge, corner, inside = [1.0, 0.5], [1.0, 1.0], [0.3, 0.6]
    # first the side world_to_cell gives (east / north), then the other
    assert np.allclose(_off_edges(np.array([edge, corner, inside]), grid, every),
                       [[1.0 + e, 0.5], [1.0 + e, 1.0 + e], inside])
    assert np.allclose(_off_edges(np.array([edge, corner]), grid, only_00), [[1.0 - e, 0.5], [1.0 - e, 1.0 - e]])
    only_10 = np.zeros(grid.shape, dtype=bool)
    only_10[1, 0] = True  # the corner's north-west cell
    assert np.allclose(_off_edges(np.array([corner]), grid, only_10), [[1.0 - e, 1.0 + e]])
    assert np.allclose(_off_edges(np.array([edge]), grid, np.zeros(grid.shape, bool)), [edge])  # nowhere to go


def test_a_repeated_pipe_point_adds_no_leak_place(tmp_path):
    (tmp_path / "pipes.yaml").write_text("pipes:\n  - [[8.0, 6.0], [9.0, 6.0], [9.0, 6.0], [9.0, 5.0]]\n")
    s = rooms_scenario(**{"map.pipes": str(tmp_path / "pipes.yaml"), "gas.sources.pipes_only": True})
    pts = placement_cells(s, s.load_grid())
    assert len(pts) == 4 + 4 and np.hypot(pts[:, 0] - 9.0, pts[:, 1] - 6.0).min() > 0.1


def test_score_definitions():
    conf = pd.DataFrame({"positive": [True, True, False, False, False],
                         "first_positive_s": [5.0, 9.0, np.nan, np.nan, np.nan]})
    covers = np.array([[True, False], [False, False], [True, False], [False, True], [True, True]])
    sc = score(conf, covers)
    assert sc["detected"] == 1 and sc["missed"] == 1
    assert sc["false_positives"] == 1  # step 1: positive, covers nothing
    assert sc["false_negatives"] == 3  # steps 2, 3 and 4 cover a source, read negative (4 covers two: once)
    assert sc["first_detection"][0] == 5.0 and math.isnan(sc["first_detection"][1])


def test_trial_is_deterministic_and_sources_are_covered(rooms):
    s, res = rooms
    with world_of(s, res.problem.grid) as world:
        a = run_trial(s, res.plan, res.problem.cands, world, seed=3)
        b = run_trial(s, res.plan, res.problem.cands, world, seed=3)
        c = run_trial(s, res.plan, res.problem.cands, world, seed=4)
    assert {k: v for k, v in a.row.items() if k != "wall_time_s"} == {
        k: v for k, v in b.row.items() if k != "wall_time_s"}
    assert a.setup != c.setup
    cov = coverage_of_sources(res.problem.cands, res.problem.grid, res.plan, a.setup.sources)
    assert cov.any(axis=0).all()  # a full cover sees every source cell


def test_run_bad_input(tmp_path, capsys):
    """Each bad input is one error line, exit code 2, no traceback; a leak count or spacing
    no trial can place is refused before planning."""
    (tmp_path / "ro").mkdir()
    (tmp_path / "ro" / "x").write_text("taken")
    cases = [
        (["--trials", "0", "--out", str(tmp_path / "a")], "--trials must be >= 1"),
        (["--seed", "-1", "--out", str(tmp_path / "s")], "--seed must be >= 0, got -1"),
        (["--planner", "best", "--out", str(tmp_path / "c")], "unknown planner 'best'"),
        (["--trials", "1", "--out", str(tmp_path / "ro")], "exists and is not empty"),
    ]
    for argv, message in [*((["indoor", *a], m) for a, m in cases), (["indor"], "did you mean 'indoor'")]:
        assert main(["run", *argv]) == 2, argv
        captured = capsys.readouterr()
        assert message in captured.err and captured.err.count("\n") == 1, (argv, captured.err)
        assert "Traceback" not in captured.err and "selected" not in captured.out, argv


def test_leaks_no_trial_can_place_are_refused_before_planning(tmp_path, capsys, monkeypatch):
    import gasbench.pipeline as pipeline

    def no_planning(*args, **kwargs):
        raise AssertionError("planned before the leak check")

    monkeypatch.setattr(pipeline, "plan_scenario", no_planning)
    assert main(["run", "indoor", "--trials", "2", "--set", "gas.sources.min_spacing_m=100",
                 "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ("no trial can place its leaks: " in err and "only 1 of gas.sources.count = 4 "
                                     "sources fit gas.sources.min_spacing_m = 100.0 m apart" in err)
    assert "(gas.sources.min_spacing_m from --set)" in err


def test_trials_that_cannot_place_their_leaks_are_named_up_front_and_kept_as_failed_rows(tmp_path, capsys):
    """Seed 2 of random-8 cannot fit 4 leaks 4.5 m apart, seeds 1 and 3 can: the run goes on."""
    out = tmp_path / "r"
    argv = ["run", "random-8", "--set", "sensing.radius_m=4", "--set", "gas.sources.count=4", "--set",
            "gas.sources.min_spacing_m=4.5", "--seed", "1", "--trials", "3", "--out", str(out)]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "warning: 1 of 3 trials cannot place their leaks (seeds 2) and will be failed rows" in err
    trials = pd.read_csv(out / "trials.csv")
    assert trials["seed"].tolist() == [1, 2, 3] and trials["status"].tolist() == ["ok", "error", "ok"]


def test_run_with_no_placement_cells_fails_clearly(tmp_path, capsys):
    p = tmp_path / "open.yaml"
    p.write_text("map:\n  cell_size_m: 1.0\n  ascii: |\n    ....\n    ....\n"
                 "gas: {sources: {placement: near_walls, count: 1}}\nsensing: {radius_m: 3}\n")
    assert main(["run", str(p), "--trials", "2", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "placement 'near_walls' finds no cell" in err and len(err.strip().splitlines()) == 1


def _crash_on_seed_1(monkeypatch, error: BaseException | None = None) -> None:
    """Make trial seed 1 of every run raise ``error`` (a RuntimeError), as a crashing trial would."""
    import gasbench.evaluate as ev

    real = ev.run_trial

    def flaky(scenario, plan, cands, world, seed, planner="", places=None):
        if seed == 1:
            raise error or RuntimeError("simulated crash")
        return real(scenario, plan, cands, world, seed, planner, places)

    monkeypatch.setattr(ev, "run_trial", flaky)


def test_failing_trials_become_rows_and_the_run_goes_on(rooms, monkeypatch):
    import gasbench.evaluate as ev

    s, res = rooms
    _crash_on_seed_1(monkeypatch)
    seen = []
    trials, confs, sources = ev.run_trials(s, res.plan, res.problem.grid, res.problem.cands, [0, 1, 2],
                                  on_trial=lambda row, conf, src: seen.append(row["seed"]))
    assert trials["status"].tolist() == ["ok", "error", "ok"]
    assert "simulated crash" in trials["error"].iloc[1]
    assert sorted(seen) == [0, 1, 2] and set(confs["seed"]) == {0, 2} and set(sources["seed"]) == {0, 2}
    # sys.exit() in a trial fails that trial only
    _crash_on_seed_1(monkeypatch, SystemExit(4))
    trials, _, _ = ev.run_trials(s, res.plan, res.problem.grid, res.problem.cands, [0, 1, 2])
    assert trials["status"].tolist() == ["ok", "error", "ok"] and "SystemExit" in trials["error"].iloc[1]


def test_figures_of_odd_runs(rooms, monkeypatch):
    import dataclasses

    import matplotlib

    matplotlib.use("Agg")
    import gasbench.evaluate as ev
    from gasbench.grid import from_ascii
    from gasbench.plots import new_axes, plot_execution, plot_summary

    s, res = rooms
    _crash_on_seed_1(monkeypatch)
    trials, confs, _ = ev.run_trials(s, res.plan, res.problem.grid, res.problem.cands, [0, 1, 2])
    fig = plot_summary(trials, confs, 1000.0)
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["1", "3"]  # Table I's trial numbers
    # a plan with no configuration executes and draws (no beams to colour)
    empty = dataclasses.replace(res.plan, steps=())
    field = PlumeField([Source(3.5, 2.5, 0.5, 0.3)], Wind(0.3, 0.0), "B", sigma0=0.3)
    with world_of(s, res.problem.grid) as world:
        ex = execute(empty, world, field, sensor_of(s), np.random.default_rng(1), math.radians(2))
    assert len(ex.beams["reading"]) == 0
    plot_execution(res.problem.grid, ex)
    # a long corridor is drawn narrower, not as a metre-long figure
    fig, _ = new_axes(from_ascii("\n".join(["."] * 120)))
    assert fig.get_size_inches()[1] <= 3 * fig.get_size_inches()[0]


def test_trial_and_plan_figures_draw_what_happened(rooms):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.collections import PatchCollection, PathCollection

    from gasbench.plots import plot_plan, plot_trial

    s, res = rooms
    plan = res.plan
    with world_of(s, res.problem.grid) as world:
        t = run_trial(s, plan, res.problem.cands, world, seed=0)
    conf = t.configurations
    src = np.array([[q.x, q.y] for q in t.setup.sources])
    ax = plot_trial(res.problem.grid, plan, conf, src).axes[0]
    by_colour = {}
    for pc in (c for c in ax.collections if isinstance(c, PatchCollection)):
        dashed = pc.get_facecolor().size == 0 or pc.get_facecolor()[0][3] == 0
        by_colour["fn" if dashed else matplotlib.colors.to_hex(pc.get_facecolor()[0], keep_alpha=False)] = \
            len(pc.get_paths())
    true_pos = int((conf["positive"] & ~conf["false_positive"]).sum())
    assert by_colour.get("#2ca02c", 0) == true_pos
    assert by_colour.get("#ff7f0e", 0) == int(conf["false_positive"].sum())
    assert by_colour.get("fn", 0) == int(conf["false_negative"].sum())
    dots = [c for c in ax.collections if isinstance(c, PathCollection)]
    assert np.allclose(dots[-1].get_offsets(), src)  # the leaks, where they are
    # with the trial's gas: the methane map over the sectors, a colour bar, the wind
    from gasbench.evaluate import gas_map
    from gasbench.plots import GAS_FLOOR_PPM

    gas = gas_map(s, res.problem.grid, t.setup)
    grid = res.problem.grid
    assert gas.shape == grid.shape and (gas[grid.occupied] == 0).all()
    cx, cy = grid.cell_to_world(*np.indices(grid.shape))
    for x, y in src:  # gas near every leak, at its own height
        assert gas[np.hypot(cx - x, cy - y) < 2.0].max() > 10.0
    field = field_of(s, grid, t.setup)  # the map is the trial's field at the leaks' height
    rows, cols = np.indices(grid.shape)
    x, y = grid.cell_to_world(rows.ravel(), cols.ravel())
    at_height = field.concentration(np.c_[x, y, np.full(x.size, s.gas.sources.height_m)]).reshape(grid.shape)
    np.testing.assert_array_equal(gas, at_height)
    for direction in (t.setup.wind.direction, 0.0, math.pi / 2, math.pi, 1.5 * math.pi, -2.5):
        fig = plot_trial(grid, plan, conf, src, gas=gas, wind=(direction, 0.3))
        fig.canvas.draw()
        ax = fig.axes[0]
        (image,) = [im for im in ax.images if isinstance(im.norm, matplotlib.colors.LogNorm)]
        np.testing.assert_array_equal(image.get_array().mask, gas < GAS_FLOOR_PPM)
        assert image.origin == "lower" and tuple(image.get_extent()) == tuple(grid.extent)
        assert len(fig.axes) == 2 and "above ambient" in fig.axes[1].get_ylabel()
        (arrow,) = [a for a in ax.texts if isinstance(a, matplotlib.text.Annotation)]
        (hx, hy), (tx, ty) = arrow.xy, arrow.xyann
        assert math.cos(math.atan2(hy - ty, hx - tx) - direction) > 1 - 1e-9  # towards where the air goes
        x0, x1, y0, y1 = grid.extent
        assert all(x0 <= px <= x1 and y0 <= py <= y1 for px, py in ((hx, hy), (tx, ty)))  # drawn inside
        assert arrow.get_visible() and arrow.arrow_patch is not None and arrow.arrow_patch.get_visible()
        assert any(t_.get_text() == "wind 0.30 m/s" for t_ in ax.texts)
    # the plan figure: one sector per configuration, centred on its pose, facing its heading
    ax = plot_plan(res.problem.grid, plan).axes[0]
    (sectors,) = [c for c in ax.collections if isinstance(c, PatchCollection)]
    assert len(sectors.get_paths()) == len(plan.steps)
    for path, step in zip(sectors.get_paths(), plan.steps, strict=True):
        v = path.vertices
        reach = np.hypot(v[:, 0] - step.x, v[:, 1] - step.y).max()  # Bezier control points bulge a little
        assert plan.sensing["radius_m"] <= reach <= 1.05 * plan.sensing["radius_m"]
        centroid = v.mean(axis=0) - (step.x, step.y)
        assert math.cos(math.atan2(centroid[1], centroid[0]) - step.yaw) > 0.9  # the sector faces the heading


def test_raster_rows_meet_the_floor_at_their_ranges(rooms):
    s, res = rooms
    with world_of(s, res.problem.grid) as world:
        field = PlumeField([Source(3.5, 2.5, 0.5, 0.3)], Wind(0.3, 0.0), "B", sigma0=0.3)
        one = execute(res.plan, world, field, sensor_of(s), np.random.default_rng(1), math.radians(2))
        two = execute(res.plan, world, field, sensor_of(s), np.random.default_rng(1), math.radians(2),
                      ground_ranges=(6.0, 2.0))
    assert (two.configurations["n_beams"] == 2 * one.configurations["n_beams"]).all()
    b = two.beams
    ground = b["hit_ground"]
    horizontal = np.hypot(*(b["end"][:, :2] - b["origin"][:, :2]).T)
    row2 = np.tile(np.repeat([False, True], 46), len(res.plan.steps))
    assert np.allclose(horizontal[row2 & ground], 2.0, atol=0.01)
    assert np.allclose(horizontal[~row2 & ground], 6.0, atol=0.01)
    with pytest.raises(GasbenchError, match="ground_ranges_m"):
        apply_overrides(s, {"sensing.ground_ranges_m": [7.0]})
    assert apply_overrides(s, {"sensing.ground_ranges_m": [6.0, 2.0]}).sensing.sensing_time == 2 * 90 / 10


def test_meander_reaches_the_trial_field():
    from gasbench.evaluate import draw_trial, field_of, trial_rng
    from gasbench.scenario import apply_overrides, load_scenario

    sc = load_scenario("indoor")
    grid = sc.load_grid()
    setup = draw_trial(sc, grid, 0, trial_rng(sc, 0))
    assert field_of(sc, grid, setup).random_fraction == 0.0  # off in the shipped scenario
    on = apply_overrides(sc, {"gas.sigma_v_m_s": 0.2})
    field = field_of(on, grid, draw_trial(on, grid, 0, trial_rng(on, 0)))
    u = max(setup.wind.speed, sc.gas.min_wind_m_s)
    assert field.random_fraction == pytest.approx(0.08 / (u**2 + 0.08))


def test_indoor_leaks_reflect_off_their_walls_and_outdoor_has_none():
    from gasbench.evaluate import draw_trial, field_of, trial_rng

    sc = load_scenario("indoor")
    grid = sc.load_grid()
    for seed in range(3):
        setup = draw_trial(sc, grid, seed, trial_rng(sc, seed))
        field = field_of(sc, grid, setup)
        assert field.reflect_walls and all(field.wall_faces)  # every pipe leak sits on a wall
        off = apply_overrides(sc, {"gas.reflect_walls": False})
        assert field_of(off, grid, draw_trial(off, grid, seed, trial_rng(off, seed))).wall_faces == ((),) * 4
    # unset, the key follows line_of_sight; set true without line of sight, it is refused
    out = load_scenario("outdoor")
    assert out.gas.reflect_walls is None and not out.gas.walls_reflect and sc.gas.walls_reflect
    grid = out.load_grid()
    assert not field_of(out, grid, draw_trial(out, grid, 0, trial_rng(out, 0))).reflect_walls
    assert not apply_overrides(sc, {"gas.line_of_sight": False}).gas.walls_reflect
    with pytest.raises(GasbenchError, match=r"gas.reflect_walls = True is not allowed; expected false \(or unset\) "
                                            r"with gas.line_of_sight: false"):
        apply_overrides(out, {"gas.reflect_walls": True})


def test_source_outcomes_take_the_best_covering_beam():
    from gasbench.evaluate import source_outcomes
    from gasbench.gas import Source
    from gasbench.sensor import TDLAS

    sensor = TDLAS(background_ppm_m=100.0, threshold_ppm_m=1000.0)
    beam_step = np.array([0, 0, 1, 1, 1, 2])
    per = np.array([[100.0, 0.0, 0.0], [300.0, 5.0, 0.0],
                    [50.0, 1800.0, 0.0], [2000.0, 10.0, 0.0], [0.0, 0.0, 0.0],
                    [0.0, 450.0, 0.0]])
    covers = np.array([[True, False, False], [False, True, False], [False, True, False]])
    src = [Source(0, 0, 0.5, 0.2), Source(1, 0, 0.5, 0.3), Source(2, 0, 0.5, 0.1)]
    from gasbench.sim.execute import _step_max

    out = source_outcomes(_step_max(per, beam_step, 3), covers, src, sensor, [10.0, np.nan, np.nan])
    # source 0: only step 0 covers it, so step 1's 2000 does not count
    assert out.loc[0, "peak_plume_ppm_m"] == 300.0 and out.loc[0, "margin"] == pytest.approx(300 / 900)
    assert out.loc[0, "rate_to_detect_g_s"] == pytest.approx(0.2 * 3.0) and bool(out.loc[0, "detected"])
    assert out.loc[1, "covering"] == 2 and out.loc[1, "peak_plume_ppm_m"] == 1800.0
    assert out.loc[1, "margin"] == pytest.approx(2.0) and not bool(out.loc[1, "detected"])
    assert out.loc[2, "covering"] == 0 and math.isnan(out.loc[2, "margin"])


def test_trial_margins_agree_with_the_readings(rooms):
    s, res = rooms
    sensor = s.sensor
    with world_of(s, res.problem.grid) as world:
        for seed in range(4):
            t = run_trial(s, res.plan, res.problem.cands, world, seed=seed)
            per = t.execution.beams["integral_by_source"]
            np.testing.assert_allclose(per.sum(axis=1), t.execution.beams["integral"], rtol=1e-12)
            # reading = integral + background + N(0, noise^2) (clipped at 0, never reached here)
            beams = t.execution.beams
            noise = beams["reading"] - beams["integral"] - sensor.background_ppm_m
            assert abs(noise.mean()) < 4 * sensor.noise_std_ppm_m / math.sqrt(noise.size)
            assert noise.std() == pytest.approx(sensor.noise_std_ppm_m, rel=0.15)
            cov = coverage_of_sources(res.problem.cands, res.problem.grid, res.plan, t.setup.sources)
            reads = t.configurations["max_reading"].to_numpy()
            for j, row in t.sources.iterrows():
                assert row["covering"] == cov[:, j].sum()
                # a leak's own gas never exceeds the total column the sensor read (up to noise)
                best = reads[cov[:, j]].max() - sensor.background_ppm_m + 6 * sensor.noise_std_ppm_m
                assert row["peak_plume_ppm_m"] <= best
                # well above the limit on its own gas, a covered leak is always detected
                if row["margin"] > 1 + 6 * sensor.noise_std_ppm_m / (sensor.threshold_ppm_m - sensor.background_ppm_m):
                    assert row["detected"]


def test_detection_limit_line_counts_the_weak_leaks():
    from gasbench.cli import _limit_line

    src = pd.DataFrame({"covering": [1, 2, 1, 0], "detected": [True, False, True, False],
                        "margin": [4.0, 0.5, 0.8, np.nan], "rate_g_s": [0.4, 0.1, 0.2, 0.3]})
    line = _limit_line(src)
    assert line.startswith("detection limit: 2 of 3 covered leaks below it")
    assert "would need 1.2-2.0x their rate" in line
    assert "undetected: 1, of which 1 below the limit (margins 0.50, rates 0.10 g/s)" in line
    assert line.endswith("median margin 0.8")


def test_detection_limit_line_names_leaks_whose_gas_reaches_no_covering_beam():
    # margin 0: no rate would do (the plume never meets a covering beam); not "inf x"
    from gasbench.cli import _limit_line

    src = pd.DataFrame({"covering": [1, 1, 1], "detected": [True, False, True],
                        "margin": [0.0, 0.5, 3.0], "rate_g_s": [0.3, 0.1, 0.2]})
    line = _limit_line(src)
    assert "1 would need 2.0x their rate; 1 put none of their gas on a covering beam" in line
    assert "inf" not in line


def test_summary_histogram_counts_every_configuration_and_margin_0_stays_on_the_plot():
    import matplotlib

    matplotlib.use("Agg")
    from gasbench.plots import plot_summary

    rng = np.random.default_rng(0)
    r = np.concatenate([[0.0, 131.5708805325716, 6515.041152300885], rng.uniform(100, 5000, 21)])
    confs = pd.DataFrame({"max_reading": r, "sources_covered": np.arange(24) % 3 == 0})
    trials = pd.DataFrame({"status": ["ok"], "sources": [2], "detected": [1], "false_positives": [0],
                           "false_negatives": [1]})
    sources = pd.DataFrame({"covering": [1, 1], "detected": [True, False], "margin": [0.0, 0.5],
                            "rate_g_s": [0.3, 0.1]})
    fig = plot_summary(trials, confs, 1000.0, sources)
    heights = sum(p.get_height() for p in fig.axes[1].patches)
    assert heights == len(confs)  # none lost at the ends of the log bins, zeros included
    offsets = np.concatenate([c.get_offsets() for c in fig.axes[2].collections])
    assert len(offsets) == 2 and np.isfinite(offsets).all() and offsets[:, 1].min() > 0


def test_summary_figure_when_every_reading_is_equal_or_not_finite(tmp_path):
    import io

    import matplotlib

    matplotlib.use("Agg")
    from gasbench.plots import plot_summary

    # one configuration of 360 beams over a 3 x 3 map: a single reading, so the log bins'
    # range is a point; `gasbench run` must still write summary.png
    out = tmp_path / "run"
    assert main(["run", "random-3", "--radius", "20", "--fov", "360", "--set", "gas.sources.count=1",
                 "--trials", "1", "--out", str(out)]) == 0
    assert len(pd.read_csv(out / "configurations.csv")) == 1 and (out / "summary.png").stat().st_size > 0
    trials = pd.DataFrame({"status": ["ok"], "sources": [1], "detected": [0], "false_positives": [0],
                           "false_negatives": [1]})
    for readings, counted in (([250.0] * 3, 3), ([250.0, 250.0 * (1 + 1e-12)], 2), ([np.nan, 40.0], 1),
                              ([np.nan, np.inf], 0)):
        confs = pd.DataFrame({"max_reading": readings, "sources_covered": [1] + [0] * (len(readings) - 1)})
        fig = plot_summary(trials, confs, 1000.0)
        fig.savefig(io.BytesIO(), format="png")
        assert sum(p.get_height() for p in fig.axes[1].patches) == counted, readings


def test_plot_functions_annotate_every_parameter_and_give_units():
    import inspect
    import typing

    import gasbench.plots as plots
    from gasbench.candidates import Candidates
    from gasbench.grid import OccupancyGrid
    from gasbench.plan import Plan
    from gasbench.sim.execute import Execution

    names = {**vars(plots), "pd": pd, "Candidates": Candidates, "OccupancyGrid": OccupancyGrid, "Plan": Plan,
             "Execution": Execution}
    for name in plots.__all__:
        fn = getattr(plots, name)
        params = inspect.signature(fn).parameters.items()
        unannotated = [p for p, v in params if v.annotation is inspect.Parameter.empty]
        assert not unannotated, (name, unannotated)
        typing.get_type_hints(fn, globalns=names)  # every hint names a real type
    assert typing.get_type_hints(plots.plot_plan, globalns=names)["cands"] == Candidates | None
    assert "threshold: the sensor's detection threshold [ppm·m]" in " ".join(plots.plot_summary.__doc__.split())
    assert "vmax: top of the colour scale [ppm·m]" in " ".join(plots.plot_execution.__doc__.split())


def test_figure_legends_sit_where_they_leave_the_map_readable(rooms):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from gasbench.plots import plot_execution, plot_plan, plot_trial

    s, res = rooms
    grid, plan = res.problem.grid, res.plan
    with world_of(s, grid) as world:
        t = run_trial(s, plan, res.problem.cands, world, seed=0)
    src = np.array([[q.x, q.y] for q in t.setup.sources])
    # the function's own figure: one legend, under the map
    for fig in (plot_plan(grid, plan), plot_trial(grid, plan, t.configurations, src)):
        assert len(fig.legends) == 1 and fig.axes[0].get_legend() is None
    # panels of a caller's figure: a legend in each, none stacked on the figure
    fig = Figure(layout="constrained")
    left, right = fig.subplots(1, 2)
    plot_plan(grid, plan, ax=left)
    plot_trial(grid, plan, t.configurations, src, ax=right)
    assert not fig.legends and left.get_legend() is not None and right.get_legend() is not None
    # the readings' colour scale always reaches the threshold it marks
    fig = plot_execution(grid, t.execution, threshold=1e6)
    (cbar,) = [a for a in fig.axes[1:]]
    assert cbar.get_xlim()[1] >= 1e6 and any(line.get_xdata()[0] == 1e6 for line in cbar.lines)


def test_a_pipe_no_leak_can_sit_on_is_named(tmp_path, capsys):
    # pipes[1] runs off the map, pipes[2] down the middle of a room, away from every wall
    (tmp_path / "pipes.yaml").write_text("pipes:\n  - [[1.0, 6.0], [9.0, 6.0]]\n  - [[40.0, 40.0], [60.0, 40.0]]\n"
                                         "  - [[2.75, 2.25], [2.75, 3.75]]\n")
    s = rooms_scenario(**{"map.pipes": str(tmp_path / "pipes.yaml"), "gas.sources.pipes_only": True})
    grid = s.load_grid()
    assert idle_pipes(s, grid) == [1, 2]
    assert len(placement_cells(s, grid)) > 0
    import yaml

    sc = tmp_path / "rooms.yaml"
    sc.write_text(yaml.safe_dump({k: v for k, v in s.to_dict().items() if k != "path"}))
    assert main(["run", str(sc), "--trials", "1", "--set", "gas.sources.count=1", "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err
    assert "pipes[1] has no point in a free cell beside a wall" in err and "pipes[2] has no point" in err
    assert "pipes[0]" not in err


def test_trial_frames_are_in_trial_order_whatever_order_trials_finish_in():
    from gasbench.evaluate import CONFIG_COLUMNS, SOURCE_COLUMNS, TRIAL_COLUMNS, trial_frames

    def row(seed):
        return {"scenario": "s", "planner": "p", "seed": seed, "sources": 1, "status": "ok"}

    def part(seed, columns):
        return pd.DataFrame({c: [seed, seed] if c == "seed" else [0, 1] for c in columns if c != "trial"})

    # seeds 5, 6, 7: 7 finished first, then 5; 6 still runs
    rows = {7: row(7), 5: row(5)}
    confs = {s: part(s, CONFIG_COLUMNS) for s in (7, 5)}
    f = trial_frames([5, 6, 7], rows, confs, {s: part(s, SOURCE_COLUMNS) for s in (7, 5)})
    assert f.trials[["seed", "trial"]].values.tolist() == [[5, 1], [7, 3]]  # Table I's columns 1 and 3
    assert f.configurations["trial"].tolist() == [1, 1, 3, 3]
    assert list(f.trials.columns) == list(TRIAL_COLUMNS)


def test_a_leak_is_credited_to_the_configurations_that_see_its_cell(rooms):
    _, res = rooms
    grid, cands, plan = res.problem.grid, res.problem.cands, res.plan
    x, y = grid.cell_to_world(cands.cells[:, 0], cands.cells[:, 1])  # a leak in every free cell
    leaks = [Source(float(a), float(b), 0.5, 0.1) for a, b in zip(x, y, strict=True)]
    seen = cands.VT[[step.candidate for step in plan.steps]].toarray()  # (steps, free cells)
    assert len({row.tobytes() for row in seen}) == len(plan.steps)  # every step sees other cells
    np.testing.assert_array_equal(coverage_of_sources(cands, grid, plan, leaks), seen)


def test_the_trial_generator_draws_leaks_wind_then_the_sensor_noise(rooms):
    from gasbench.evaluate import draw_trial, trial_rng

    s, res = rooms
    with world_of(s, res.problem.grid) as world:
        t = run_trial(s, res.plan, res.problem.cands, world, seed=5)
    rng = trial_rng(s, 5)
    assert draw_trial(s, res.problem.grid, 5, rng) == t.setup
    expected = sensor_of(s).read(t.execution.beams["integral"], rng)  # the same generator, next
    np.testing.assert_array_equal(t.execution.beams["reading"], expected)


def test_trials_draw_from_the_scenario_ranges_in_its_units(rooms):
    from gasbench.evaluate import draw_trial, trial_rng

    s, res = rooms
    wide = apply_overrides(s, {"gas.sources.rate_g_s": [0.1, 0.5], "gas.wind.speed_m_s": [0.2, 1.0],
                               "gas.wind.direction_deg": [90.0, 180.0], "gas.wind.stability": ["A", "F"]})
    setups = [draw_trial(wide, res.problem.grid, k, trial_rng(wide, k)) for k in range(30)]
    rates = np.array([q.rate for st in setups for q in st.sources])
    speeds = np.array([st.wind.speed for st in setups])
    towards = np.array([st.wind.direction for st in setups])  # [rad], from degrees
    assert 0.1 <= rates.min() and rates.max() <= 0.5 and np.ptp(rates) > 0.25
    assert 0.2 <= speeds.min() and speeds.max() <= 1.0 and np.ptp(speeds) > 0.5
    assert math.pi / 2 <= towards.min() and towards.max() <= math.pi and np.ptp(towards) > 1.0
    assert {st.stability for st in setups} == {"A", "F"}


def test_the_trial_field_takes_every_gas_setting_of_the_scenario(rooms):
    from gasbench.evaluate import draw_trial, trial_rng

    s, res = rooms
    grid = res.problem.grid
    sc = apply_overrides(s, {"gas.min_wind_m_s": 0.7, "gas.sigma0_m": 0.2, "gas.virtual_source": False,
                             "gas.sigma_v_m_s": 0.3, "gas.reflect_walls": False})
    setup = draw_trial(sc, grid, 0, trial_rng(sc, 0))
    field = field_of(sc, grid, setup)
    assert (field.min_wind_speed, field.sigma0, field.virtual_source, field.sigma_v) == (0.7, 0.2, False, 0.3)
    assert field.u == 0.7 and field.occlusion is grid and not field.reflect_walls  # the wind is 0.3 m/s
    assert field.sources == setup.sources and field.wind == setup.wind and field.stability == setup.stability
    assert field_of(apply_overrides(sc, {"gas.line_of_sight": False}), grid, setup).occlusion is None


def test_a_trial_row_and_its_configurations_tell_the_same_outcome(rooms):
    s, res = rooms
    s = apply_overrides(s, {"gas.sources.count": 2, "gas.sources.rate_g_s": [0.05, 0.3]})  # some too weak
    threshold = s.sensor.threshold_ppm_m
    seen = {"fp": 0, "fn": 0, "tp": 0, "two_firsts": 0}
    with world_of(s, res.problem.grid) as world:
        for seed in range(6):
            t = run_trial(s, res.plan, res.problem.cands, world, seed=seed)
            conf, row = t.configurations, t.row
            # a configuration reads positive when its largest reading is above the threshold
            assert (conf["positive"] == (conf["max_reading"] > threshold)).all()
            covering = conf["sources_covered"] > 0
            assert (conf["false_positive"] == (conf["positive"] & ~covering)).all()
            assert (conf["false_negative"] == (~conf["positive"] & covering)).all()
            assert row["false_positives"] == conf["false_positive"].sum()
            assert row["false_negatives"] == conf["false_negative"].sum()
            assert row["positives"] == conf["positive"].sum()
            assert row["detection_rate"] == row["detected"] / row["sources"]
            # the trial's first detection is the earliest of its leaks'
            firsts = t.sources["first_detection_s"].dropna()
            assert (math.isnan(row["first_detection_s"]) and firsts.empty) or row["first_detection_s"] == firsts.min()
            seen["two_firsts"] += firsts.nunique() == 2
            seen["fp"] += row["false_positives"]
            seen["fn"] += row["false_negatives"]
            seen["tp"] += int((conf["positive"] & covering).sum())
    assert all(seen.values()), seen  # the trials had every kind of outcome


class _DiesWhenUnpickled:
    """Stands in for the plan: the worker process that unpickles it exits at once."""

    def __reduce__(self):
        import os

        return os._exit, (3,)


def test_a_worker_that_dies_is_an_error_that_says_what_to_check(rooms):
    # a script without `if __name__ == "__main__":` kills its spawned workers the same way;
    # before, the run ended in concurrent.futures' BrokenProcessPool traceback
    from gasbench.evaluate import run_trials

    scenario, res = rooms
    with pytest.raises(GasbenchError, match=r"worker process died, 2 of 2 trial\(s\) unfinished \(seeds 0, 1\).*"
                                            r"__name__"):
        run_trials(scenario, _DiesWhenUnpickled(), res.problem.grid, res.problem.cands, [0, 1], workers=2)
