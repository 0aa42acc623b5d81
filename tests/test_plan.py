"""Plans: JSON round trip, valid pose paths whose times add up, `gasbench plan` and `simulate`."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import rooms_scenario

from gasbench.cli import main
from gasbench.errors import GasbenchError
from gasbench.grid import load_ros_map
from gasbench.pipeline import load_problem, plan_scenario
from gasbench.plan import Plan
from gasbench.scenario import load_scenario


@pytest.fixture(scope="module")
def indoor():
    return plan_scenario(load_scenario("indoor"), planner="greedy")


def test_plan_covers_and_paths_are_walks_with_the_reported_times(indoor):
    res = indoor
    plan, graph, cands = res.plan, res.problem.graph, res.problem.cands
    assert cands.covers_all(plan.candidates)
    assert sorted(plan.candidates.tolist()) == sorted(res.cover.selected.tolist())
    prev = graph.pose(res.problem.start)
    clock = 0.0
    for step in plan.steps:
        assert step.path[0] == prev and step.path[-1] == (step.row, step.col, step.heading)
        nodes = [graph.node(np.flatnonzero((graph.cells == [r, c]).all(1))[0], h) for r, c, h in step.path]
        assert graph.path_time(nodes) == pytest.approx(step.travel_time_s)
        clock += step.travel_time_s
        assert step.arrival_s == pytest.approx(clock)
        clock += step.sensing_time_s
        prev = step.path[-1]
    assert plan.return_path[0] == prev and plan.return_path[-1] == graph.pose(res.problem.start)
    assert plan.mission_time_s == pytest.approx(clock + plan.return_time_s)
    assert plan.travel_time_s == pytest.approx(res.tour.cost)


def test_json_round_trip_is_exact(indoor, tmp_path):
    p = indoor.plan.save(tmp_path / "plan.json")
    back = Plan.load(p)
    assert back == indoor.plan
    assert json.loads(p.read_text())["schema"] == "gasbench.plan/1"
    data = json.loads(p.read_text())
    data["schema"] = "gasbench.plan/0"
    (tmp_path / "old.json").write_text(json.dumps(data))
    with pytest.raises(GasbenchError, match="schema"):
        Plan.load(tmp_path / "old.json")
    with pytest.raises(GasbenchError, match=r"plan file: file not found: .*missing\.json"):
        Plan.load(tmp_path / "missing.json")


def test_schema_docstring_names_every_key_a_plan_writes(indoor):
    """The module docstring is the plan JSON's documentation: every key that
    ``Plan.to_dict`` writes (but the free-form stage names of ``timings``) is in it."""
    import gasbench.plan

    doc = gasbench.plan.__doc__
    schema = doc[doc.index("JSON schema"):doc.index("Each ``path``")]
    data = indoor.plan.to_dict()
    keys = set(data)
    for section in ("grid", "sensing", "motion", "start", "totals", "bounds"):
        keys |= set(data[section])
    keys |= set(data["steps"][0])
    missing = sorted(k for k in keys if f'"{k}"' not in schema)
    assert not missing, f"plan.json keys missing from gasbench.plan's schema docstring: {missing}"


@pytest.mark.parametrize("name", ["indoor", "outdoor"])
def test_greedy_and_tour_cover_the_paper_maps(name):
    problem = load_problem(load_scenario(name))
    res = plan_scenario(problem.scenario, planner="greedy", problem=problem)
    assert problem.cands.covers_all(res.cover.selected)
    assert problem.grid.n_free == {"indoor": 1126, "outdoor": 3494}[name]


def test_plan_cli_writes_plan_grid_and_figure(tmp_path, capsys):
    out = tmp_path / "p"
    assert main(["plan", "indoor", "--planner", "greedy", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for key in ("free cells      1126", "lower bound", "selected", "mission time", "stage times"):
        assert key in text
    plan = Plan.load(out / "plan.json")
    grid = load_ros_map(out / plan.grid["file"])
    assert grid.fingerprint() == plan.grid["fingerprint"]
    assert (out / "plan.png").stat().st_size > 10_000
    assert main(["plan", "indoor", "--out", str(out)]) == 2  # never overwritten silently
    assert "exists and is not empty" in capsys.readouterr().err


def test_simulate_cli_writes_one_row_per_beam(tmp_path, capsys):
    import pandas as pd

    sc = tmp_path / "rooms.yaml"
    import yaml

    sc.write_text(yaml.safe_dump({k: v for k, v in rooms_scenario().to_dict().items() if k != "path"}))
    assert main(["plan", str(sc), "--out", str(tmp_path / "p")]) == 0
    out = tmp_path / "s"
    assert main(["simulate", str(sc), "--plan", str(tmp_path / "p" / "plan.json"), "--sources", "3.5,2.5",
                 "--out", str(out)]) == 0
    beams = pd.read_csv(out / "readings.csv")
    plan = Plan.load(tmp_path / "p" / "plan.json")
    assert len(beams) == len(plan.steps) * 46 and beams["step"].nunique() == len(plan.steps)
    assert (out / "readings.png").exists() and (out / "world.png").exists()
    assert "sources: (3.50, 2.50)" in capsys.readouterr().out
    # the scenario's scan pattern applies: aimed beams meet the walls at the aim height
    assert main(["simulate", str(sc), "--plan", str(tmp_path / "p" / "plan.json"), "--sources", "3.5,2.5",
                 "--set", "sensing.aim_height_m=0.5", "--out", str(tmp_path / "aimed")]) == 0
    aimed = pd.read_csv(tmp_path / "aimed" / "readings.csv")
    on_wall = (aimed["hit_body"] >= 0) & ~aimed["hit_ground"]
    assert on_wall.sum() > 20 and np.allclose(aimed.loc[on_wall, "end_z"], 0.5, atol=0.01)
    assert not np.allclose(beams.loc[(beams["hit_body"] >= 0) & ~beams["hit_ground"], "end_z"], 0.5, atol=0.01)
    assert main(["simulate", str(sc), "--plan", str(tmp_path / "p" / "plan.json"), "--sources", "3;4",
                 "--out", str(tmp_path / "bad")]) == 2
    assert "is not 'x,y'" in capsys.readouterr().err
    assert main(["simulate", "indoor", "--plan", str(tmp_path / "p" / "plan.json"),
                 "--out", str(tmp_path / "other")]) == 2
    assert "another grid" in capsys.readouterr().err


def test_unwritable_out_folder_is_one_clear_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["plan", "indoor", "--planner", "greedy", "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert "cannot write to output folder" in err and len(err.strip().splitlines()) == 1


def test_malformed_plan_file_names_the_file(indoor, tmp_path):
    good = indoor.plan.to_dict()
    for name, data in (("value.json", {**good, "return_time_s": "n/a"}), ("list.json", [1, 2])):
        f = tmp_path / name
        f.write_text(json.dumps(data))
        with pytest.raises(GasbenchError, match=rf"{name}: not a valid gasbench plan"):
            Plan.load(f)


def test_plan_cli_tour_and_time_limit_flags(tmp_path, capsys):
    travel = {}
    for method in ("rnn", "improved", "exact"):
        out = tmp_path / method
        assert main(["plan", "random-10-s3", "--tour", method, "--time-limit", "30", "--out", str(out)]) == 0
        d = json.loads((out / "plan.json").read_text())
        assert d["tour_method"] == method
        travel[method] = d["totals"]["travel_time_s"]
    assert travel["exact"] <= travel["improved"] + 1e-9 <= travel["rnn"] + 2e-9
    capsys.readouterr()
    # a map exact does not prove in 1 s: the plan is its incumbent, and says so
    assert main(["plan", "random-26-s3", "--planner", "exact", "--time-limit", "1", "--set", "sensing.fov_deg=90",
                 "--out", str(tmp_path / "tl")]) == 0
    assert "[exact, time_limit]" in capsys.readouterr().out


# -- bad plan files: a clear error naming the file, the key and what is allowed -----------

@pytest.fixture(scope="module")
def rooms():
    return plan_scenario(rooms_scenario(), planner="greedy")


def test_plan_file_that_is_a_folder_or_not_utf8_names_the_file(tmp_path):
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(GasbenchError, match=r"dir\.json: the plan file is a folder"):
        Plan.load(tmp_path / "dir.json")
    (tmp_path / "latin1.json").write_bytes('{"scenario": "caf\xe9"}'.encode("latin-1"))
    with pytest.raises(GasbenchError, match=r"latin1\.json: the plan file is not UTF-8"):
        Plan.load(tmp_path / "latin1.json")
    (tmp_path / "dup.json").write_text('{"schema": "gasbench.plan/1", "schema": "gasbench.plan/1"}')
    with pytest.raises(GasbenchError, match=r"dup\.json: .*key 'schema' is given twice"):
        Plan.load(tmp_path / "dup.json")


def _set(path: str, value):
    """A change to the plan dict: ``path`` like ``steps.0.path.0.2``; value ``DEL`` deletes."""
    def change(d):
        *head, last = path.split(".")
        for k in head:
            d = d[int(k)] if isinstance(d, list) else d[k]
        last = int(last) if isinstance(d, list) else last
        if value == "DEL":
            del d[last]
        else:
            d[last] = value
    return change


BAD_PLANS = {  # the reviewer's tampered plans (and more): change -> text the error must contain
    "nhead0": (_set("sensing.n_headings", 0),
        "sensing.n_headings = 0 is not allowed; expected a positive multiple of 4"),
    "nhead6": (_set("sensing.n_headings", 6), "sensing.n_headings = 6"),
    "nhead_bool": (_set("sensing.n_headings", True), "sensing.n_headings = true"),
    "heading_big": (_set("steps.0.path.0.2", 99),
        "steps[0].path[0][2] (heading) = 99 is not allowed; expected a heading in [0, 4)"),
    "path_offgrid": (_set("steps.0.path.0.0", -1),
        "steps[0].path[0][0] (row) = -1 is not allowed; expected a row in [0, 7)"),
    "path_empty": (_set("steps.0.path", []), "steps[0].path = [] is not allowed; expected a non-empty list of poses"),
    "path_pair": (_set("steps.0.path.0", [1, 1]),
        "steps[0].path[0] = [1, 1] is not allowed; expected a pose [row, col, heading]"),
    "path_float": (_set("steps.0.path.0.1", 1.5), "steps[0].path[0][1] (col) = 1.5"),
    "path_end": (_set("steps.0.path.4", [3, 1, 1]),
        "steps[0].path[4] = [3, 1, 1] is not allowed; expected the step's own pose [row, col, heading] = [3, 1, 0]"),
    "radius_str": (_set("sensing.radius_m", "abc"),
        'sensing.radius_m = "abc" is not allowed; expected a finite number > 0 m'),
    "radius_neg": (_set("sensing.radius_m", -5), "sensing.radius_m = -5"),
    "radius_inf": (_set("sensing.radius_m", float("inf")), "sensing.radius_m = Infinity"),
    "step_radius": (_set("steps.1.radius_m", 0), "steps[1].radius_m = 0 is not allowed"),
    "fov_nan": (_set("sensing.fov_rad", float("nan")), "sensing.fov_rad = NaN"),
    "fov_wide": (_set("steps.0.fov_rad", 7.0), "steps[0].fov_rad = 7.0"),
    "min_range": (_set("sensing.min_range_m", 6.0), "sensing.min_range_m = 6.0 is not allowed; expected a blind zone"),
    "ts_neg": (_set("sensing.sensing_time_s", -100),
        "sensing.sensing_time_s = -100 is not allowed; expected a finite number >= 0 s"),
    "step_ts_neg": (_set("steps.2.sensing_time_s", -1), "steps[2].sensing_time_s = -1"),
    "travel_inf": (_set("steps.0.travel_time_s", float("inf")), "steps[0].travel_time_s = Infinity"),
    "motion_str": (_set("motion.move_time_s", "x"),
        'motion.move_time_s = "x" is not allowed; expected a finite number > 0 s'),
    "rotate_neg": (_set("motion.rotate_time_s", -1), "motion.rotate_time_s = -1"),
    "motion_missing": (_set("motion.rotate_time_s", "DEL"), "motion has no 'rotate_time_s'"),
    "step_xstr": (_set("steps.0.x", "abc"), 'steps[0].x = "abc" is not allowed; expected a finite number'),
    "step_candidate": (_set("steps.0.candidate", "7"), 'steps[0].candidate = "7"'),
    "step_extra": (_set("steps.0.foo", 1), "unknown key 'steps[0].foo'; allowed: candidate"),
    "step_missing": (_set("steps.1.arrival_s", "DEL"), "steps[1] has no 'arrival_s'"),
    "step_list": (_set("steps.0", [1, 2]), "steps[0] = [1, 2] is not allowed; expected a JSON object"),
    "grid_str": (_set("grid", "x"), 'grid = "x" is not allowed; expected a JSON object with keys fingerprint, shape'),
    "grid_shape": (_set("grid.shape", [0, 10]), "grid.shape[0] = 0"),
    "grid_cell": (_set("grid.cell_size", 0), "grid.cell_size = 0 is not allowed; expected a finite number > 0 m"),
    "grid_missing": (_set("grid.shape", "DEL"), "grid has no 'shape'"),
    "sensing_list": (_set("sensing", []), "sensing = [] is not allowed; expected a JSON object with keys n_headings"),
    "sensing_missing": (_set("sensing.radius_m", "DEL"), "sensing has no 'radius_m' (needs n_headings, radius_m"),
    "sensing_typo": (_set("sensing.radius", 4.0), "unknown key 'sensing.radius' (did you mean 'radius_m'?)"),
    "start_heading": (_set("start.heading", 4), "start.heading = 4 is not allowed; expected a heading in [0, 4)"),
    "start_yaw": (_set("start.yaw", None), "start.yaw = null"),
    "steps_dict": (_set("steps", {}), "steps = {} is not allowed; expected a list of steps"),
    "steps_null": (_set("steps", None), "steps = null"),
    "return_empty": (_set("return_path", []), "return_path = [] is not allowed; expected a non-empty list of poses"),
    "return_time": (_set("return_time_s", "n/a"),
        'return_time_s = "n/a" is not allowed; expected a finite number >= 0 s'),
    "scenario_int": (_set("scenario", 3), "scenario = 3 is not allowed; expected a string"),
    "timings": (_set("timings.cover", "fast"), 'timings.cover = "fast"'),
    "bounds": (_set("bounds", []), "bounds = [] is not allowed"),
    "top_typo": (_set("step", []), "unknown key 'step' (did you mean 'steps'?)"),
    # fields that repeat others must agree with them (execute uses the others)
    "candidate_heading": (_set("steps.0.candidate", 1),
        "steps[0].candidate = 1 is not allowed; expected a candidate of heading 0"),
    "step_x_elsewhere": (_set("steps.0.x", 99.0),
        "steps[0].x = 99.0 is not allowed; expected 1.5 (the centre of column 1 [m])"),
    "step_yaw_other": (_set("steps.0.yaw", 3.0), "steps[0].yaw = 3.0 is not allowed; expected 0 (heading 0 of 4"),
    "step_ts_other": (_set("steps.0.sensing_time_s", 1000), "steps[0].sensing_time_s = 1000 is not allowed; "
                      "expected 9 (sensing.sensing_time_s)"),
    "step_radius_other": (_set("steps.1.radius_m", 0.123), "steps[1].radius_m = 0.123 is not allowed; expected"),
    "step_fov_other": (_set("steps.1.fov_rad", 0.5), "steps[1].fov_rad = 0.5 is not allowed; expected"),
    "travel_other": (_set("steps.0.travel_time_s", 500), "steps[0].travel_time_s = 500 is not allowed; expected 6 "
                     "(the time of steps[0].path [s])"),
    "travel_off_10ms": (_set("steps.0.travel_time_s", 6.01), "steps[0].travel_time_s = 6.01 is not allowed; "
                        "expected 6 (the time of steps[0].path [s])"),  # agree to 1e-6 s, not to a rounding
    "arrival_other": (_set("steps.1.arrival_s", 0), "steps[1].arrival_s = 0 is not allowed; expected"),
    "return_other": (_set("return_time_s", 1e6), "return_time_s = 1000000.0 is not allowed; expected"),
    "totals_other": (_set("totals.mission_time_s", 0), "totals.mission_time_s = 0 is not allowed; expected"),
    "start_x_elsewhere": (_set("start.x", 999.0), "start.x = 999.0 is not allowed; expected 1.5 (the centre"),
    "start_yaw_other": (_set("start.yaw", 5.0), "start.yaw = 5.0 is not allowed; expected 0 (heading 0 of 4"),
}


@pytest.mark.parametrize("name", BAD_PLANS)
def test_bad_plan_value_names_the_file_key_and_what_is_allowed(rooms, tmp_path, name):
    change, message = BAD_PLANS[name]
    data = json.loads(json.dumps(rooms.plan.to_dict()))
    change(data)
    f = tmp_path / f"{name}.json"
    f.write_text(json.dumps(data))
    with pytest.raises(GasbenchError) as info:
        Plan.load(f)
    text = str(info.value)
    assert text.startswith(f"{f}: not a valid gasbench plan") and message in text, text


def test_plan_without_the_optional_keys_still_loads(rooms, tmp_path):
    data = json.loads(json.dumps(rooms.plan.to_dict()))
    for key in ("totals",):
        del data[key]
    del data["sensing"]["min_range_m"]  # files from before the blind zone: 0
    del data["grid"]["file"]
    data["grid"]["fingerprint"] = None
    back = Plan.from_dict(data)
    assert back.steps == rooms.plan.steps and back.mission_time_s == rooms.plan.mission_time_s
    assert Plan.from_dict(rooms.plan.to_dict()) == rooms.plan


def test_a_plan_loads_from_the_folder_that_holds_it(rooms, tmp_path):
    rooms.plan.save(tmp_path / "run" / "plan.json")
    assert Plan.load(tmp_path / "run") == rooms.plan  # a run or plan folder, as simulate --plan takes it
    (tmp_path / "empty").mkdir()
    # a folder is allowed, so the error says what it lacks
    with pytest.raises(GasbenchError, match=r"empty: the plan file is a folder, and it holds no plan\.json; "
                       r"give a plan\.json, or the folder"):
        Plan.load(tmp_path / "empty")


@pytest.mark.parametrize("planner", ["greedy", "conv-spp"])
def test_diagonal_and_free_turn_plans_round_trip(planner, tmp_path):
    """8 headings (diagonal moves cost √2 t_c) with free rotations (t_r = 0): the plan the
    planner writes passes the load-time checks of its travel times and reads back equal."""
    sc = rooms_scenario(**{"sensing.headings": 8, "motion.rotate_time_s": 0.0})
    plan = plan_scenario(sc, planner=planner).plan
    assert any(abs(a[0] - b[0]) == abs(a[1] - b[1]) == 1 for st in plan.steps
               for a, b in zip(st.path, st.path[1:], strict=False))  # some step moves diagonally
    back = Plan.load(plan.save(tmp_path / "plan.json"))
    assert back == plan and back.mission_time_s == plan.mission_time_s


def test_plans_at_any_valid_scenario_limit_load(rooms):
    # the plan file has no caps of its own: whatever a valid scenario plans, simulate loads
    # (a radius beyond the sensor's range is refused by execute, against the scenario)
    data = json.loads(json.dumps(rooms.plan.to_dict()))
    H = data["sensing"]["n_headings"]
    data["sensing"]["n_headings"] = 3604  # every heading h of H becomes h * 3604 / H, at the same angle
    data["sensing"]["radius_m"] = 150.0
    data["start"]["heading"] *= 3604 // H

    def finer(path):
        return [[r, c, h * 3604 // H] for r, c, h in path]

    for step in data["steps"]:
        step["radius_m"] = 150.0
        step["heading"] *= 3604 // H
        step["candidate"] = step["candidate"] // H * 3604 + step["heading"]
        step["path"] = finer(step["path"])
    data["return_path"] = finer(data["return_path"])
    back = Plan.from_dict(data)
    assert back.sensing["n_headings"] == 3604 and back.sensing["radius_m"] == 150.0


class _NoRobot:
    """A world whose robot may not be touched: the plan must be refused before the mission."""

    def __init__(self, grid):
        self.grid = grid

    @property
    def robot(self):
        raise AssertionError("the mission started")


def _with_step(plan, i, **changes):
    import dataclasses

    steps = list(plan.steps)
    steps[i] = dataclasses.replace(steps[i], **changes)
    return dataclasses.replace(plan, steps=tuple(steps))


def test_execute_refuses_poses_off_the_free_cells_and_path_jumps_before_the_mission(rooms):
    import dataclasses

    from gasbench.evaluate import sensor_of
    from gasbench.sim.execute import _check_route, execute

    plan, grid = rooms.plan, rooms.problem.grid
    sensor = sensor_of(rooms.problem.scenario)
    _check_route(plan, grid)  # the planner's own plan passes
    s0 = plan.steps[0]
    assert s0.path == ((1, 1, 0), (1, 1, 1), (2, 1, 1), (3, 1, 1), (3, 1, 0)) and grid.occupied[0].all()
    cases = {
        # the pose in a wall (the file is well formed: the path ends at the step)
        "in_wall": (_with_step(plan, 0, row=0, col=1, heading=3, path=((1, 1, 0), (1, 1, 3), (0, 1, 3))),
                    "steps[0].path[2] = (0, 1, 3) is on an obstacle of the grid executed on"),
        "off_grid": (_with_step(plan, 0, path=((-1, 1, 0), *s0.path)),
                     "steps[0].path[0] = (-1, 1, 0) is off the grid executed on: it has 7 rows x 10 columns"),
        "heading": (_with_step(plan, 0, path=(*s0.path[:-1], (3, 1, 4))), "steps[0].path[4] = (3, 1, 4) has heading 4"),
        # step 1 must start at the start pose, later steps where the previous one ended
        "not_at_start": (_with_step(plan, 0, path=s0.path[1:]),
                         "steps[0].path[0] = (1, 1, 1) is not where the robot is: a path starts at the previous "
                         "pose, here (1, 1, 0) (the start pose)"),
        "jump": (_with_step(plan, 1, path=plan.steps[1].path[1:]),
                 "steps[1].path[0] = (3, 2, 0) is not where the robot is: a path starts at the previous pose, "
                 "here (3, 1, 0) (step 1's pose)"),
        "teleport": (_with_step(plan, 1, path=((3, 1, 0), (3, 4, 0), (3, 4, 3), (3, 4, 2))),
                     "steps[1].path[1]: plan path step (3, 1, 0) -> (3, 4, 0) is not a forward move"),
        "not_at_step": (_with_step(plan, 0, path=s0.path[:-1]), "steps[0].path[3] = (3, 1, 1) is not (3, 1, 0)"),
        # with 12 headings, heading 1 (30°) has no forward move (the pose graph has none)
        "off_lattice": (dataclasses.replace(_with_step(plan, 0, row=1, col=2, heading=1,
                                                       path=((1, 1, 0), (1, 1, 1), (1, 2, 1))),
                                            sensing={**plan.sensing, "n_headings": 12}),
                        "steps[0].path[2]: plan path step (1, 1, 1) -> (1, 2, 1) moves along heading 1 (30°), off "
                        "the 45° lattice"),
        # with 8 headings, a diagonal move past the corner of the wall stub (row 3, col 5)
        "corner": (dataclasses.replace(_with_step(plan, 0, row=4, col=5, heading=1,
                                                  path=((1, 1, 0), (1, 1, 1), (2, 2, 1), (3, 3, 1), (3, 3, 0),
                                                        (3, 4, 0), (3, 4, 1), (4, 5, 1))),
                                       sensing={**plan.sensing, "n_headings": 8}),
                   "steps[0].path[7]: the diagonal move (3, 4, 1) -> (4, 5, 1) cuts the corner of a cell that is "
                   "not free"),
        # a half turn in one step (the pose graph turns one heading at a time)
        "half_turn": (_with_step(plan, 0, path=((1, 1, 0), (1, 1, 2), (1, 1, 1), *s0.path[2:])),
                      "steps[0].path[1]: plan path jumps from heading 0 to 2 at cell (1, 1)"),
        "empty": (_with_step(plan, 2, path=()), "steps[2].path is empty"),
        # the candidate of another cell with the same heading (Plan.load only checks the heading)
        "candidate": (_with_step(plan, 0, candidate=s0.candidate + 4), "steps[0].candidate = "
                      f"{s0.candidate + 4} is not the candidate of its pose (row 3, col 1, heading 0) on this grid: "
                      f"{s0.candidate}"),
        "no_return": (dataclasses.replace(plan, return_path=plan.return_path[:-2]),
                      "return_path[12] = (2, 1, 3) is not (1, 1, 0) (the start pose)"),
        "return_jump": (dataclasses.replace(plan, return_path=plan.return_path[1:]),
                        "return_path[0] = (2, 6, 1) is not where the robot is"),
        "start_in_wall": (dataclasses.replace(plan, start={**plan.start, "row": 0}),
                          "start pose (start.row, start.col, start.heading) = (0, 1, 0) is on an obstacle"),
        "radius": (dataclasses.replace(plan, sensing={**plan.sensing, "radius_m": 50.0}),
                   "plan sensing.radius_m = 50 m is not allowed; expected a radius > 0 m and at most the sensor's "
                   "max_range_m = 30 m"),
        "sensing_time": (dataclasses.replace(plan, sensing={**plan.sensing, "sensing_time_s": -9.0}),
                         "plan sensing.sensing_time_s = -9 s is not allowed"),
    }
    for name, (bad, message) in cases.items():
        with pytest.raises(GasbenchError) as info:
            execute(bad, _NoRobot(grid), None, sensor, np.random.default_rng(0))
        assert message in str(info.value), (name, str(info.value))


def test_simulate_with_given_sources_needs_no_random_placement(tmp_path, capsys):
    # no wall: near_walls placement finds no cell, yet the user's own leak needs none
    sc = tmp_path / "open.yaml"
    sc.write_text("map:\n  cell_size_m: 1.0\n  ascii: |\n    ......\n    ..?...\n    ......\n"
                  "gas: {sources: {placement: near_walls, count: 1}}\nsensing: {radius_m: 3}\n"
                  "motion: {start: [0.5, 0.5, 0]}\n")
    assert main(["plan", str(sc), "--out", str(tmp_path / "p")]) == 0
    plan = str(tmp_path / "p" / "plan.json")
    assert main(["simulate", str(sc), "--plan", plan, "--sources", "4.5,1.5", "--out", str(tmp_path / "s")]) == 0
    assert "sources: (4.50, 1.50)" in capsys.readouterr().out
    assert main(["simulate", str(sc), "--plan", plan, "--out", str(tmp_path / "r")]) == 2
    assert "finds no cell for a source" in capsys.readouterr().err
    # a leak where the map knows nothing (row 1, col 2) is refused, naming the cell
    assert main(["simulate", str(sc), "--plan", plan, "--sources", "2.5,1.5", "--out", str(tmp_path / "u")]) == 2
    assert "(2.5, 1.5) m is in cell (row 1, col 2), which is unknown; leaks go in free cells" in \
        capsys.readouterr().err


def test_simulate_checks_the_scoring_memory_before_it_executes(tmp_path, capsys, monkeypatch):
    # scoring builds the candidates; a build the memory guard refuses is refused before the
    # (maybe long) execution, not after it with readings.csv half a result
    import gasbench.pipeline
    import gasbench.sim.execute

    sc = tmp_path / "open.yaml"
    sc.write_text("map:\n  cell_size_m: 1.0\n  ascii: |\n    ######\n    #....#\n    ######\n"
                  "sensing: {radius_m: 3}\nmotion: {start: [1.5, 1.5, 0]}\n")
    assert main(["plan", str(sc), "--out", str(tmp_path / "p")]) == 0

    def refuse(*args, **kwargs):
        raise GasbenchError("building the visibility needs too much memory")

    monkeypatch.setattr(gasbench.pipeline, "check_build_memory", refuse)
    monkeypatch.setattr(gasbench.sim.execute, "execute", lambda *a, **k: pytest.fail("executed the plan"))
    capsys.readouterr()
    assert main(["simulate", str(sc), "--plan", str(tmp_path / "p"), "--sources", "2.5,1.5",
                 "--out", str(tmp_path / "s")]) == 2
    assert "needs too much memory" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_simulate_takes_rates_refuses_empty_sources_and_other_sensing(tmp_path, capsys):
    sc = tmp_path / "open.yaml"
    sc.write_text("map:\n  cell_size_m: 1.0\n  ascii: |\n    ######\n    #....#\n    ######\n"
                  "sensing: {radius_m: 3}\nmotion: {start: [1.5, 1.5, 0]}\n")
    assert main(["plan", str(sc), "--out", str(tmp_path / "p")]) == 0
    plan = str(tmp_path / "p" / "plan.json")
    assert main(["simulate", str(sc), "--plan", plan, "--sources", "3.5,1.5,0.05;2.5,1.5",
                 "--out", str(tmp_path / "s")]) == 0
    out = capsys.readouterr().out
    assert "sources: (3.50, 1.50) 0.050 g/s; (2.50, 1.50) 0.300 g/s" in out  # the default: the range's middle
    for sources, message in (("", "give at least one 'x,y' (leave --sources out for random leaks)"),
                             ("3.5,1.5,0", "the rate must be > 0 g/s"),
                             ("3.5,1.5,0.1,9", "is not 'x,y' [m] or 'x,y,rate'")):
        assert main(["simulate", str(sc), "--plan", plan, "--sources", sources, "--out", str(tmp_path / "x")]) == 2
        assert message in capsys.readouterr().err
    # the robot executes the plan's sectors: other sensing flags are refused, not ignored
    for flags, message in ((["--radius", "2"], "sensing.radius_m = 3, not 2"),
                           (["--fov", "60"], "sensing.fov_deg = 90, not 60"),
                           (["--headings", "8"], "sensing.headings = 4, not 8"),
                           (["--set", "sensing.min_range_m=0.5"], "sensing.min_range_m = 0, not 0.5"),
                           (["--set", "sensing.sensing_time_s=1"], "sensing time [s] = 9, not 1"),
                           (["--set", "motion.rotate_time_s=5"], "motion.rotate_time_s = 2, not 5")):
        assert main(["simulate", str(sc), "--plan", plan, *flags, "--out", str(tmp_path / "y")]) == 2
        assert f"was planned with {message}" in capsys.readouterr().err
    assert main(["simulate", str(sc), "--plan", plan, "--sources", "50,50", "--out", str(tmp_path / "z")]) == 2
    assert "(50, 50) m is off the map, which spans x 0..6 m and y 0..3 m" in capsys.readouterr().err


def test_simulate_writes_runs_configuration_and_source_tables_and_prints_the_wind(tmp_path, capsys):
    import re

    import pandas as pd
    import yaml

    from gasbench.evaluate import CONFIG_COLUMNS, SOURCE_COLUMNS, draw_trial, trial_rng

    scenario = rooms_scenario(**{"gas.wind.speed_m_s": [0.5, 2.0], "gas.wind.stability": ["A", "D", "F"]})
    sc = tmp_path / "rooms.yaml"
    sc.write_text(yaml.safe_dump({k: v for k, v in scenario.to_dict().items() if k != "path"}))
    assert main(["run", str(sc), "--seed", "3", "--trials", "1", "--out", str(tmp_path / "r")]) == 0
    capsys.readouterr()
    out = tmp_path / "s"
    assert main(["simulate", str(sc), "--plan", str(tmp_path / "r"), "--seed", "3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "wrote" in text and "configurations.csv sources.csv readings.csv" in text
    conf = pd.read_csv(out / "configurations.csv")
    assert list(conf.columns) == CONFIG_COLUMNS
    assert list(pd.read_csv(out / "sources.csv").columns) == SOURCE_COLUMNS
    # the run's plan in trial seed 3: the rows gasbench run wrote for that trial, byte for byte
    for name in ("configurations.csv", "sources.csv"):
        assert (out / name).read_text() == (tmp_path / "r" / name).read_text(), name
    # ... and they agree with this execution's beams
    beams = pd.read_csv(out / "readings.csv")
    plan = Plan.load(tmp_path / "r")
    assert len(conf) == len(plan.steps) and conf["step"].tolist() == list(range(len(plan.steps)))
    assert (conf["seed"] == 3).all() and (conf["trial"] == 1).all()
    np.testing.assert_allclose(conf["max_reading"], beams.groupby("step")["reading_ppm_m"].max().to_numpy())
    assert conf["n_beams"].tolist() == beams.groupby("step").size().tolist()
    assert conf["positive"].tolist() == (conf["max_reading"] > scenario.sensor.threshold_ppm_m).tolist()
    # the wind line is trial seed 3's wind, in the units it names
    wind, stability = (lambda t: (t.wind, t.stability))(draw_trial(scenario, scenario.load_grid(), 3,
                                                                   trial_rng(scenario, 3)))
    line = next(ln for ln in text.splitlines() if ln.startswith("wind: "))
    m = re.fullmatch(r"wind: ([\d.]+) m/s towards (-?\d+)° \(counter-clockwise from east\), stability class (\w)",
                     line)
    assert m, line
    assert float(m[1]) == pytest.approx(wind.speed, abs=0.005) and 0.5 <= float(m[1]) <= 2.0
    assert int(m[2]) == round(np.degrees(wind.direction)) and m[3] == stability
    trials = pd.read_csv(tmp_path / "r" / "trials.csv")
    assert float(m[1]) == pytest.approx(trials["wind_speed_m_s"][0], abs=0.005) and m[3] == trials["stability"][0]


# -- boundaries and fields the checks above leave out ----------------------------------

def _plan_dict(rooms):
    return json.loads(json.dumps(rooms.plan.to_dict()))


def test_a_full_circle_sensor_loads_and_a_wider_one_is_refused(rooms):
    import math

    data = _plan_dict(rooms)
    for part in (data["sensing"], *data["steps"]):
        part["fov_rad"] = 2 * math.pi  # a 360° sweep: the widest a sensor sees
    assert Plan.from_dict(data).steps[0].fov_rad == 2 * math.pi
    data["sensing"]["fov_rad"] = 2 * math.pi + 1e-3
    with pytest.raises(GasbenchError, match=r"sensing\.fov_rad = 6\.284\d* is not allowed; expected a finite "
                                            r"number in \(0, 6\.28319\] rad"):
        Plan.from_dict(data)


@pytest.mark.parametrize("value", [-0.5, True])
def test_a_stage_timing_is_a_number_of_seconds_not_below_0(rooms, value):
    data = _plan_dict(rooms)
    data["timings"]["cover"] = value
    with pytest.raises(GasbenchError) as info:
        Plan.from_dict(data, where="p.json")
    assert str(info.value) == (f"p.json: not a valid gasbench plan: timings.cover = {json.dumps(value)} is not "
                               "allowed; expected a finite number >= 0 s")


def test_a_bound_that_is_not_finite_is_written_as_null(rooms, tmp_path):
    import dataclasses
    import math

    from gasbench.plan import build_plan

    problem, cover, tour, plan = rooms.problem, rooms.cover, rooms.tour, rooms.plan
    nodes = np.concatenate([[problem.start], cover.selected]).astype(np.int64)
    rebuilt = build_plan(
        scenario=plan.scenario, grid=problem.grid, cands=problem.cands, graph=problem.graph,
        cover=dataclasses.replace(cover, lower_bound=-math.inf), tour=dataclasses.replace(tour, lower_bound=math.nan),
        start_node=problem.start, dist_pred=problem.graph.shortest(nodes), tour_nodes=nodes,
        sensing_time=plan.sensing["sensing_time_s"], radius_m=plan.sensing["radius_m"])
    assert rebuilt.bounds["cover_lower_bound_s"] is None and rebuilt.bounds["tour_lower_bound_s"] is None
    json.dumps(rebuilt.to_dict(), allow_nan=False)  # strict JSON: no Infinity or NaN in the file
    assert Plan.load(rebuilt.save(tmp_path / "plan.json")).steps == plan.steps


def test_the_blind_zone_is_written_in_metres_on_any_cell_size():
    scenario = rooms_scenario(**{"map.cell_size_m": 0.5, "sensing.radius_m": 3.0, "sensing.min_range_m": 1.0})
    plan = plan_scenario(scenario, planner="greedy").plan
    assert plan.sensing["min_range_m"] == pytest.approx(1.0)  # what `gasbench simulate` checks the scenario by
    assert plan.grid["cell_size"] == 0.5
