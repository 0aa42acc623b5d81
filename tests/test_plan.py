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
    with pytest.raises(GasbenchError, match="not found"):
        Plan.load(tmp_path / "missing.json")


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
