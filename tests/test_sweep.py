"""Sweeps: spec validation, stable task ids, the ledger, local and Dask executors,
lost workers, a killed driver, and the report.

The Dask tests start a real ``LocalCluster(processes=True)`` on 127.0.0.1.  Tests
that kill processes are marked slow (CI runs them).
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures as cf
import dataclasses
import math
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from gasbench.cli import main
from gasbench.errors import GasbenchError
from gasbench.sweep import (
    LEDGER_NAME,
    STATUSES,
    Ledger,
    SweepSummary,
    _spec_for_args,
    expand,
    load_spec,
    run_sweep,
    run_task,
    spec_from_dict,
)

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "experiments" / "smoke.yaml"
EXPERIMENTS = ["fig7.yaml", "table1.yaml", "sensitivity.yaml", "smoke.yaml", "convspp_params.yaml"]


def _spec(**kw):
    data = {"name": "t", "kind": "plan", "scenarios": ["random"], "overrides": {"sensing.radius_m": 4.0},
            "grid": {"map.random.n": [5, 6]}, "planners": ["greedy"]}
    data.update(kw)
    return spec_from_dict(data)


def _deterministic(ledger_dir: Path) -> dict[str, tuple]:
    """What a task's inputs determine: params, metrics, status, error (no timings, worker)."""
    with Ledger(ledger_dir / LEDGER_NAME, readonly=True) as led:
        return {r["task_id"]: (r["params"], r["metrics"], r["status"], r["error"], r["trials"]) for r in led.rows()}


def _pid(worker: str) -> int:
    return int(worker.split()[0].rsplit(":", 1)[1])


def _killer():
    """(killed pids, on_result hook) that SIGKILLs the worker of the first result, once."""
    killed: list[int] = []

    def kill_one(task, row):
        if not killed and row.get("worker"):
            killed.append(_pid(row["worker"]))
            os.kill(killed[0], signal.SIGKILL)

    return killed, kill_one


def _long_spec(tmp_path: Path, n_maps: int = 12) -> Path:
    """~2 × n_maps tasks of 0.05-1.5 s each on 12 × 12 maps: long enough to kill things mid-way."""
    path = tmp_path / "long.yaml"
    path.write_text(yaml.safe_dump({
        "name": "long", "kind": "plan", "scenarios": ["random"], "overrides": {"sensing.radius_m": 6.0},
        "grid": {"map.random.n": [12], "map.random.seed": {"start": 0, "stop": n_maps - 1}},
        "planners": ["conv-spp", "exact"], "time_limit_s": 20,
    }))
    return path


# -- spec -----------------------------------------------------------------------------

@pytest.mark.parametrize("name", EXPERIMENTS)
def test_experiment_specs_expand(name):
    spec = load_spec(REPO / "experiments" / name)
    tasks = expand(spec)
    assert tasks and len({t.id for t in tasks}) == len(tasks)


def test_fig7_spec_is_the_papers_grid():
    spec = load_spec(REPO / "experiments" / "fig7.yaml")
    g = spec.grid[0]
    assert min(g["map.random.n"]) == 3 and max(g["map.random.n"]) == 70
    assert len(g["map.random.seed"]) == 10
    assert set(g["sensing.radius_m"]) == {15, 30} and set(g["sensing.fov_deg"]) == {180, 90}
    assert spec.time_limit_s and spec.overrides["map.random.obstacle_fraction"] == 0.1
    tasks = expand(spec)
    sizes = collections.defaultdict(set)
    for t in tasks:
        sizes[t.planner].add(t.params["map.random.n"])
    assert sizes["conv-spp"] == sizes["greedy"] == set(g["map.random.n"])
    assert sizes["exact"] == {n for n in g["map.random.n"] if n <= 26}  # the paper's brute-force range
    assert len(tasks) == 12 * 10 * 4 * 2 + 7 * 10 * 4


def test_grid_blocks_may_name_their_own_planners():
    spec = _spec(grid=[{"map.random.n": [5, 6], "planners": ["greedy", "conv-spp"]},
                       {"map.random.n": [5], "planners": "exact"},
                       {"map.random.n": [7]}], planners=["random"])
    got = sorted((t.params["map.random.n"], t.planner) for t in expand(spec))
    assert got == [(5, "conv-spp"), (5, "exact"), (5, "greedy"), (6, "conv-spp"), (6, "greedy"), (7, "random")]
    assert spec.swept_keys == ["map.random.n"]
    assert spec_from_dict(spec.to_dict()).grid == spec.grid  # round-trips
    with pytest.raises(GasbenchError, match=r"grid\[1\]: unknown planner 'exakt'.*did you mean 'exact'"):
        _spec(grid=[{"map.random.n": [5]}, {"map.random.n": [5], "planners": ["exakt"]}])



def test_cli_grid_override_replaces_the_axis_in_every_block(capsys):
    """fig7.yaml has two blocks (conv-SPP + greedy on every size, exact up to 26 x 26);
    --grid replaces the axis in both, so every planner runs on exactly the given sizes."""
    spec = REPO / "experiments" / "fig7.yaml"
    assert main(["sweep", str(spec), "--dry-run", "--grid", "map.random.n=3,30", "--grid", "map.random.seed=0"]) == 0
    assert "24 plan task(s)" in capsys.readouterr().out  # 2 sizes x 4 (r, φ) x 3 planners
    args = argparse.Namespace(spec=str(spec), resume=None, out=None, time_limit=None, timeout=None,
                              grid=["map.random.n=3,30", "map.random.seed=0"])
    tasks = expand(_spec_for_args(args)[0])
    by_size = collections.Counter((t.params["map.random.n"], t.planner) for t in tasks)
    assert by_size == {(n, p): 4 for n in (3, 30) for p in ("conv-spp", "greedy", "exact")}


def test_grid_override_refuses_a_repeated_key(capsys):
    spec = REPO / "experiments" / "smoke.yaml"
    assert main(["sweep", str(spec), "--dry-run", "--grid", "map.random={n: 3, n: 4}"]) == 2
    assert "--grid map.random: cannot read the values '{n: 3, n: 4}' (duplicate key 'n'" in capsys.readouterr().err


@pytest.mark.parametrize(("change", "message"), [
    ({"kind": "plann"}, "did you mean 'plan'"),
    ({"planners": ["conv_spp"]}, "did you mean 'conv-spp'"),
    ({"grids": {}}, "unknown key 'grids'"),
    ({"seeds": [0, 1]}, "'seeds' is for kind 'run'"),
    ({"grid": {"map.random.n": []}}, "has no values"),
    ({"grid": {"map.random.n": {"start": 3}}}, "stop inclusive"),
    ({"time_limit_s": -1}, "time_limit_s"),
    ({"tour": "fast"}, "tour"),
    ({"scenarios": []}, "scenarios"),
    ({"name": ".hidden"}, "name = '.hidden' is not allowed; expected a non-empty name without path separators"),
    ({"name": "a/b"}, "name = 'a/b' is not allowed"),
    ({"name": 3}, "name = 3 is not allowed"),
])
def test_spec_errors_are_clear(change, message):
    with pytest.raises(GasbenchError, match=message):
        _spec(**change)


def test_bad_grid_key_or_value_fails_at_expansion():
    with pytest.raises(GasbenchError, match=r"sensing\.raduis_m"):
        expand(_spec(grid={"sensing.raduis_m": [5]}))
    with pytest.raises(GasbenchError, match=r"sensing\.fov_deg"):
        expand(_spec(grid={"sensing.fov_deg": [400]}))
    with pytest.raises(GasbenchError, match="unknown scenario"):
        expand(_spec(scenarios=["nowhere"]))


def test_ranges_blocks_and_products():
    spec = _spec(grid=[{"map.random.n": {"start": 3, "stop": 9, "step": 3}, "map.random.seed": [0, 1]},
                       {"sensing.fov_deg": [90, 180]}], planners=["greedy", "conv-spp"])
    tasks = expand(spec)
    assert spec.grid[0]["map.random.n"] == (3, 6, 9)
    assert len(tasks) == (3 * 2 + 2) * 2
    assert tasks[0].params == {"map.random.n": 3, "map.random.seed": 0} and tasks[0].planner == "greedy"
    assert spec.swept_keys == ["map.random.n", "map.random.seed", "sensing.fov_deg"]


def test_a_float_range_has_the_values_as_written():
    """{start: 1.0, stop: 2.0, step: 0.1} is 1.0, 1.1, ..., 2.0 (not 1.7000000000000002), so
    the task of 1.7 is the one a list [1.7] gives and is not run twice; a start with many
    digits keeps them all."""
    spec = _spec(grid={"sensing.radius_m": {"start": 1.0, "stop": 2.0, "step": 0.1}})
    assert spec.grid[0]["sensing.radius_m"] == tuple(round(1.0 + i / 10, 1) for i in range(11))
    listed = expand(_spec(grid={"sensing.radius_m": [1.7]}))
    assert listed[0].id in {t.id for t in expand(spec)}
    fine = _spec(grid={"sensing.radius_m": {"start": 2.123456789012345, "stop": 3, "step": 0.5}})
    assert fine.grid[0]["sensing.radius_m"] == (2.123456789012345, 2.623456789012345)
    quarter = _spec(grid={"sensing.radius_m": {"start": 1.0, "stop": 2.0, "step": 0.25}})  # the step's decimals
    assert quarter.grid[0]["sensing.radius_m"] == (1.0, 1.25, 1.5, 1.75, 2.0)


def test_what_plan_ids_leave_out_leaves_the_plan_as_it_was(tmp_path):
    """Each key of PLAN_INDEPENDENT is left out of plan-task ids: changing it must give the
    same id and the very same plan (if a planner starts to read one, this fails)."""
    from gasbench.pipeline import plan_scenario
    from gasbench.scenario import apply_overrides, load_scenario
    from gasbench.sweep import PLAN_INDEPENDENT

    (tmp_path / "pipes.yaml").write_text("pipes:\n  - [[1.0, 1.0], [6.0, 1.0]]\n")
    changes = {"description": "other", "gas.sources.count": 1, "sensor.threshold_ppm_m": 400.0,
               "trials.count": 3, "map.obstacle_height_m": 1.5, "map.pipes": str(tmp_path / "pipes.yaml"),
               "sensing.sweep_step_deg": 2.0, "sensing.sensor_height_m": 1.2, "sensing.aim_height_m": 0.4}
    assert {k.partition(".")[0] if k.partition(".")[0] in ("gas", "sensor", "trials") else k
            for k in changes} == set(PLAN_INDEPENDENT)
    base = apply_overrides(load_scenario("random-8"), {"sensing.radius_m": 4.0})
    plan = plan_scenario(base, planner="greedy").plan.to_dict()
    base_id = expand(_spec(scenarios=["random-8"], grid={"map.random.n": [8]}))[0].id
    for key, value in changes.items():
        other = plan_scenario(apply_overrides(base, {key: value}), planner="greedy").plan.to_dict()
        assert other["steps"] == plan["steps"] and other["totals"] == plan["totals"], key
        if key != "trials.count":  # a plan spec refuses trials.* overrides: a scenario file below
            spec = _spec(scenarios=["random-8"], grid={"map.random.n": [8]},
                         overrides={"sensing.radius_m": 4.0, key: value})
            assert expand(spec)[0].id == base_id, key
    # trials set by the scenario file itself
    ids = []
    for i, trials in enumerate(("", "trials: {count: 3, seed: 7}\n")):
        f = tmp_path / f"s{i}.yaml"
        f.write_text(f"base: random\nname: same\nmap: {{random: {{n: 8}}}}\n{trials}")
        ids.append(expand(_spec(scenarios=[str(f)], grid={"map.random.n": [8]}))[0].id)
    assert ids[0] == ids[1]


def test_plan_task_ids_do_not_depend_on_the_leaks_or_the_sensor():
    """A plan does not depend on the gas or sensor settings: changing their defaults
    must not make every plan task of an existing ledger new (run twice, counted twice);
    run tasks do depend on them."""
    plain = {t.id for t in expand(_spec())}
    other = {"gas.sources.rate_g_s": [0.01, 0.02], "sensor.threshold_ppm_m": 500, "gas.wind.speed_m_s": [1, 2]}
    assert {t.id for t in expand(_spec(overrides={"sensing.radius_m": 4.0, **other}))} == plain
    assert {t.id for t in expand(_spec(overrides={"sensing.radius_m": 5.0}))}.isdisjoint(plain)
    run = {"name": "r", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"], "trials": 1}
    assert expand(spec_from_dict(run))[0].id != expand(spec_from_dict(
        {**run, "overrides": {"sensor.threshold_ppm_m": 500}}))[0].id


def test_a_ledger_of_another_task_schema_is_not_resumed(tmp_path, capsys):
    """Its ids were made another way: resuming would run and count its tasks again."""
    import gasbench.sweep as sweep

    out = tmp_path / "sw"
    assert main(["sweep", str(SMOKE), "--out", str(out), "--workers", "1", "--max-tasks", "1"]) == 0
    with Ledger(out / "results.sqlite") as led:
        assert led.get_meta("task_schema") == sweep.TASK_SCHEMA
        led.con.execute("DELETE FROM meta WHERE key = 'task_schema'")  # as a ledger made before the key
        led.con.commit()
    capsys.readouterr()
    for dry in ([], ["--dry-run"]):
        assert main(["sweep", str(SMOKE), "--out", str(out), "--workers", "1", *dry]) == 2
        err = capsys.readouterr().err
        assert f"ids of task schema 1, this gasbench makes schema {sweep.TASK_SCHEMA}" in err, dry
    with pytest.raises(GasbenchError, match="task schema"):  # the library path too
        run_sweep(expand(load_spec(SMOKE)), out, workers=1)
    assert main(["report", str(out), "--no-figures"]) == 0


def test_task_ids_are_stable_content_hashes():
    a = {t.params["map.random.n"]: t.id for t in expand(_spec())}
    b = {t.params["map.random.n"]: t.id for t in expand(_spec(name="other", grid={"map.random.n": [6, 5]}))}
    assert a == b                                   # same content, same id (name and order do not matter)
    c = {t.params["map.random.n"]: t.id for t in expand(_spec(overrides={"sensing.radius_m": 5.0}))}
    assert not set(a.values()) & set(c.values())    # different scenario, different ids
    d = expand(_spec(time_limit_s=10))
    assert not {t.id for t in d} & set(a.values())
    assert all(len(t.id) == 16 for t in d)
    # the tour and the trial count are part of what a task computes, so of its id
    assert not {t.id for t in expand(_spec(tour="rnn"))} & set(a.values())
    run = {"name": "r", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"], "seeds": [0]}
    assert expand(spec_from_dict({**run, "trials": 3}))[0].id != expand(spec_from_dict({**run, "trials": 4}))[0].id


def test_run_task_metrics_are_sums_over_its_trials():
    spec = spec_from_dict({"name": "r", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
                           "overrides": {"sensing.radius_m": 4.0}, "seeds": [0], "trials": 3})
    row = run_task(expand(spec)[0])
    m, trials = row["metrics"], row["trials"]
    assert row["status"] == "ok" and len(trials) == 3
    for key in ("sources", "detected", "false_positives", "false_negatives"):
        assert m[key] == sum(t[key] for t in trials), key
    assert m["detection_rate"] == pytest.approx(m["detected"] / m["sources"])


def test_max_tasks_and_cli_time_limit(tmp_path):
    s = run_sweep(expand(_spec()), tmp_path, workers=1, max_tasks=1)
    assert s.done == 1 and len(_deterministic(tmp_path)) == 1
    args = argparse.Namespace(spec=str(SMOKE), resume=None, out=None, time_limit=5.0, timeout=None, grid=None)
    assert {t.time_limit_s for t in expand(_spec_for_args(args)[0])} == {5.0}


def test_run_spec_seeds_and_trials():
    spec = spec_from_dict({"name": "r", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
                           "seeds": [0, 5], "trials": 3})
    tasks = expand(spec)
    assert [(t.seed, t.trials) for t in tasks] == [(0, 3), (5, 3)]


def test_a_grid_over_the_trial_seed_and_count_sets_each_tasks_trials():
    """``trials.seed`` and ``trials.count`` as grid axes give each task its own trials."""
    spec = spec_from_dict({"name": "r", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
                           "grid": {"trials.seed": [0, 50], "trials.count": [1, 3]}})
    assert sorted((t.seed, t.trials) for t in expand(spec)) == [(0, 1), (0, 3), (50, 1), (50, 3)]


@pytest.mark.parametrize("data, message", [
    ({"kind": "plan", "grid": {"trials.seed": [0, 1]}}, "grid: 'trials.seed' has no effect on kind 'plan'"),
    ({"kind": "run", "seeds": [0], "grid": {"trials.seed": [0, 1]}}, "grid: 'trials.seed' and the spec's 'seeds'"),
    ({"kind": "run", "trials": 2, "grid": {"trials.count": [1, 3]}}, "grid: 'trials.count' and the spec's 'trials'"),
    ({"kind": "plan", "overrides": {"trials.seed": 50}}, "overrides: 'trials.seed' has no effect on kind 'plan'"),
    ({"kind": "run", "seeds": [0], "overrides": {"trials.seed": 50}},
     "overrides: 'trials.seed' and the spec's 'seeds'"),
    ({"kind": "run", "trials": 2, "overrides": {"trials.count": 7}},
     "overrides: 'trials.count' and the spec's 'trials'"),
    # the same, written as mappings
    ({"kind": "run", "trials": 2, "overrides": {"trials": {"count": 7}}},
     "overrides: 'trials.count' and the spec's 'trials'"),
])
def test_a_grid_over_the_trials_that_would_be_ignored_is_refused(data, message):
    spec = spec_from_dict({"name": "r", "scenarios": ["random-8"], "planners": ["greedy"], **data})
    with pytest.raises(GasbenchError, match=re.escape(message)):
        expand(spec)


def test_a_grid_over_the_trials_section_is_refused():
    # its column would be the report's trial count; trials.seed says what is meant
    with pytest.raises(GasbenchError, match=r"grid: sweep the trials by their keys, e\.g\. trials\.seed"):
        spec_from_dict({"name": "r", "kind": "run", "scenarios": ["random-8"],
                        "grid": {"trials": [{"seed": 0}, {"seed": 10}]}})


@pytest.mark.parametrize("data, message", [
    ({"seeds": [0, 1], "trials": 2}, "seeds 0 (2 trials) and 1 both run trial 1"),
    ({"seeds": [10, 0, 5], "trials": 6}, "seeds 0 (6 trials) and 5 both run trial 5"),
    # the count from the scenario (random's 10) or an override, not the spec
    ({"seeds": [0, 5]}, "seeds 0 (10 trials) and 5 both run trial 5"),
    ({"seeds": [0, 1], "overrides": {"trials.count": 3}}, "seeds 0 (3 trials) and 1 both run trial 1"),
    ({"grid": {"trials.seed": [0, 2]}, "overrides": {"trials.count": 3}}, "seeds 0 (3 trials) and 2 both run"),
    # across grid blocks of one condition
    ({"grid": [{"trials.seed": [0]}, {"trials.seed": [1]}], "overrides": {"trials.count": 3}},
     "seeds 0 (3 trials) and 1 both run trial 1"),
])
def test_overlapping_trial_ranges_are_refused(data, message):
    # a trial run twice would count twice in every sum
    with pytest.raises(GasbenchError, match=re.escape(message)):
        expand(spec_from_dict({"name": "r", "kind": "run", "scenarios": ["random-8"], **data}))


def test_trial_ranges_of_other_conditions_or_spaced_seeds_may_touch():
    base = {"name": "r", "kind": "run", "scenarios": ["random-8"]}
    assert len(expand(spec_from_dict({**base, "seeds": [0, 6, 12], "trials": 6}))) == 3
    # the same trials under two thresholds are two conditions, not replicates
    spec = {**base, "seeds": [0], "trials": 3, "grid": {"sensor.threshold_ppm_m": [500, 1000]}}
    assert len(expand(spec_from_dict(spec))) == 2
    spec = {**base, "grid": {"trials.seed": [0, 3]}, "overrides": {"trials.count": 3}}
    assert len(expand(spec_from_dict(spec))) == 2


# -- worker ---------------------------------------------------------------------------

def test_failing_task_becomes_error_row():
    spec = _spec(overrides={"map.random.connected": False, "map.random.obstacle_fraction": 0.4},
                 grid={"map.random.n": [8]})
    row = run_task(expand(spec)[0])
    assert row["status"] == "error" and "cannot be reached" in row["error"] and row["metrics"] == {}


def test_timeout_becomes_timeout_row():
    import dataclasses

    task = dataclasses.replace(expand(_spec(planners=["exact"], grid={"map.random.n": [12]}))[0], timeout_s=1e-3)
    row = run_task(task)
    # stopped by the deadline, not found out after the whole ILP had run
    assert row["status"] == "timeout" and row["error"] == "task exceeded its timeout of 0.001 s"


def _site(folder: Path, ascii_map: str) -> Path:
    """A scenario in ``folder`` whose ROS map is ``folder/map.yaml`` (same name everywhere)."""
    from gasbench.grid import from_ascii, save_ros_map

    folder.mkdir(parents=True)
    save_ros_map(from_ascii(ascii_map), folder, name="map")
    (folder / "scn.yaml").write_text("map: {ros: map.yaml}\nsensing: {radius_m: 3}\n")
    return folder / "scn.yaml"


def test_maps_of_one_name_but_different_content_are_different_tasks(tmp_path):
    a = _site(tmp_path / "siteA", "....\n.#..\n....")
    b = _site(tmp_path / "siteB", "....\n..#.\n....")
    c = _site(tmp_path / "siteC", "....\n.#..\n....")  # the same map as A, elsewhere
    spec = spec_from_dict({"name": "d", "kind": "plan", "scenarios": [str(a), str(b), str(c)],
                           "planners": ["greedy"]}, path=str(tmp_path / "d.yaml"))
    ids = [t.id for t in expand(spec)]
    assert len(ids) == 2  # A and B differ; C is A's map again, so A's task


def test_map_files_in_overrides_are_relative_to_the_spec(tmp_path):
    _site(tmp_path / "siteA", "....\n.#..\n....")
    spec_path = tmp_path / "ov.yaml"
    spec_path.write_text("name: ov\nkind: plan\nscenarios: [random-6]\nplanners: [greedy]\n"
                         "overrides: {map.random: null, map.ros: siteA/map.yaml}\n")
    (task,) = expand(load_spec(spec_path))
    assert task.scenario_dict["map"]["ros"] == str((tmp_path / "siteA" / "map.yaml").resolve())
    assert run_task(task)["status"] == "ok"
    spec_path.write_text(spec_path.read_text().replace("siteA/", "siteB/"))
    with pytest.raises(GasbenchError, match=r"map.ros = 'siteB/map.yaml': file not found: .*siteB/map.yaml$"):
        expand(load_spec(spec_path))


def test_a_repeated_key_in_a_spec_is_an_error(tmp_path):
    spec = tmp_path / "dup.yaml"
    spec.write_text("name: d\nkind: plan\nscenarios: [random-6]\nplanners: [greedy]\n"
                    "grid:\n  sensing.radius_m: [3, 4]\n  sensing.radius_m: [5]\n")
    with pytest.raises(GasbenchError, match=r"dup.yaml: malformed YAML \(duplicate key 'sensing.radius_m' \(line 7\)"):
        load_spec(spec)
    # a key next to a merge overrides the merged one: that is no repetition
    spec.write_text("name: d\nkind: plan\nscenarios: [random-6]\nplanners: [greedy]\n"
                    "grid:\n  - &a {sensing.radius_m: [3, 4], sensing.fov_deg: [90]}\n"
                    "  - {<<: *a, sensing.radius_m: [5]}\n")
    assert sorted(t.params["sensing.radius_m"] for t in expand(load_spec(spec))) == [3, 4, 5]


def test_negative_seeds_are_rejected_before_anything_runs():
    with pytest.raises(GasbenchError, match=r"seeds must be whole numbers >= 0, got \[-1\]"):
        spec_from_dict({"name": "n", "kind": "run", "scenarios": ["random-6"], "planners": ["greedy"],
                        "seeds": [-1]})


def test_timeout_off_the_main_thread_is_checked_when_the_task_returns():
    # Dask runs tasks in worker threads, where no alarm can interrupt them
    import dataclasses
    import threading

    task = dataclasses.replace(expand(_spec(grid={"map.random.n": [8]}))[0], timeout_s=1e-4)
    rows = []
    worker = threading.Thread(target=lambda: rows.append(run_task(task)))
    worker.start()
    worker.join()
    assert rows[0]["status"] == "timeout" and "checked after it returned" in rows[0]["error"]
    assert rows[0]["metrics"]  # the work it did is kept


def test_a_run_task_past_its_timeout_stops_and_is_a_timeout_row():
    import dataclasses

    spec = spec_from_dict({"name": "t", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
                           "trials": 300})
    task = dataclasses.replace(expand(spec)[0], timeout_s=0.5)
    row = run_task(task)
    # the deadline stops the task (not the check after it returned) and is not swallowed by
    # the per-trial error handling: no "trial failed"
    assert row["status"] == "timeout" and row["error"] == "task exceeded its timeout of 0.5 s"


def test_a_deadline_swallowed_once_fires_again():
    # an alarm that lands in a gc callback is lost there ("Exception ignored in"): the
    # deadline must still end the task, and leave no timer or handler behind
    import signal
    import time

    from gasbench.sweep import TaskTimeoutError, _deadline

    before = signal.getsignal(signal.SIGALRM)
    swallowed = []
    t0 = time.perf_counter()
    with pytest.raises(TaskTimeoutError), _deadline(0.2):
        while time.perf_counter() - t0 < 5.0:
            try:
                time.sleep(0.01)
            except TaskTimeoutError:
                if swallowed:
                    raise
                swallowed.append(time.perf_counter() - t0)  # as a gc callback would
    assert swallowed and time.perf_counter() - t0 < 1.0
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0) and signal.getsignal(signal.SIGALRM) == before


def test_plan_task_metrics():
    from gasbench.pipeline import plan_scenario
    from gasbench.scenario import scenario_from_dict

    task = expand(_spec(planners=["conv-spp"]))[0]
    row = run_task(task)
    m = row["metrics"]
    assert row["status"] == "ok" and m["configurations"] >= 1
    assert m["candidates"] == 4 * m["free_cells"] and row["timings"]["cover_s"] > 0
    # the same plan made directly: Fig. 7's bound line is the LP bound in configurations
    sd = dict(task.scenario_dict)
    scenario = scenario_from_dict(sd, path=sd.pop("path", ""))
    res = plan_scenario(scenario, planner="conv-spp")
    ts = scenario.sensing.sensing_time
    assert m["lower_bound_configurations"] == pytest.approx(res.cover.lower_bound / ts)
    assert m["lower_bound_configurations"] <= m["configurations"] + 1e-9
    assert (m["configurations"], m["objective_s"], m["mission_time_s"]) == (
        res.cover.n_selected, pytest.approx(res.cover.objective), pytest.approx(res.plan.mission_time_s))


# -- local executor, resume, report -----------------------------------------------------

def test_cli_sweep_resume_and_report(tmp_path, capsys):
    out = tmp_path / "smoke"
    assert main(["sweep", str(SMOKE), "--out", str(out), "--workers", "2"]) == 0
    first = _deterministic(out)
    assert len(first) == len(expand(load_spec(SMOKE)))
    assert all(v[2] == "ok" for v in first.values())
    with Ledger(out / LEDGER_NAME, readonly=True) as led:
        finished = {r["task_id"]: r["finished"] for r in led.rows()}
        # the driver left WAL mode as it closed: no log files beside the ledger
        assert led.con.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(LEDGER_NAME)) == [LEDGER_NAME]
    with Ledger(out / LEDGER_NAME) as led:  # while a driver writes, readers do not block it
        assert led.con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    capsys.readouterr()
    assert main(["sweep", "--resume", str(out)]) == 0             # nothing left to do
    assert "0 task(s) run" in capsys.readouterr().out
    with Ledger(out / LEDGER_NAME, readonly=True) as led:
        assert {r["task_id"]: r["finished"] for r in led.rows()} == finished
        assert [s["outcome"] for s in led.sessions()] == ["done", "done"]
    # another grid (n = 4, 5 for 4, 8) runs only the new tasks; the report is of this grid,
    # and says that the n = 8 rows of the earlier one are left out
    assert main(["sweep", str(SMOKE), "--out", str(out), "--workers", "1", "--grid", "map.random.n=4,5"]) == 0
    assert "6 task(s) run" in capsys.readouterr().out
    figs = tmp_path / "figs"
    assert main(["report", str(out), "--out", str(figs)]) == 0
    text = capsys.readouterr().out
    assert "map.random.n" in text and "conv-spp" in text
    assert "12 of 12 task(s) recorded" in text and "left out: 6 recorded task(s) of earlier specs" in text
    for name in ("results.csv", "summary.csv", "fig7a_configurations.png", "fig7b_time.png"):
        assert (figs / name).stat().st_size > 0
    import pandas as pd

    df = pd.read_csv(figs / "results.csv")
    assert len(df) == 12 and {"map.random.n", "configurations", "time_cover_s", "status", "worker"} <= set(df)
    assert sorted(set(df["map.random.n"])) == [4, 5]
    # the earlier spec, rerun into the folder, runs nothing and reports its own rows again
    assert main(["sweep", str(SMOKE), "--out", str(out), "--workers", "1"]) == 0
    assert "0 task(s) run" in capsys.readouterr().out
    assert main(["report", str(out), "--out", str(figs)]) == 0
    assert sorted(set(pd.read_csv(figs / "results.csv")["map.random.n"])) == [4, 8]
    # a report (a read-only reader) leaves no -wal or -shm file in the sweep folder
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(LEDGER_NAME)) == [LEDGER_NAME]


def test_cli_errors(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "missing.yaml")]) == 2
    assert f"sweep spec: file not found: {tmp_path / 'missing.yaml'}" in capsys.readouterr().err
    assert main(["sweep", "--resume", str(tmp_path)]) == 2
    assert main(["report", str(tmp_path)]) == 2
    assert "no results.sqlite" in capsys.readouterr().err
    assert main(["sweep", str(SMOKE), "--grid", "nonsense"]) == 2
    assert main(["sweep", str(SMOKE), "--workers", "0", "--out", str(tmp_path / "w")]) == 2
    assert main(["sweep", str(SMOKE), "--workers", "2", "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "--workers is for local processes" in capsys.readouterr().err


def test_an_unusable_sweep_folder_or_scheduler_address_is_one_clear_line(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("")
    assert main(["sweep", str(SMOKE), "--out", str(afile)]) == 2
    assert f"sweep folder {afile} is a file" in capsys.readouterr().err
    assert main(["sweep", str(SMOKE), "--out", str(afile / "below")]) == 2
    assert f"cannot write to sweep folder {afile / 'below'}" in capsys.readouterr().err
    pytest.importorskip("distributed")
    assert main(["sweep", str(SMOKE), "--scheduler", "foo://bar", "--out", str(tmp_path / "d")]) == 2
    assert "cannot connect to the Dask scheduler at foo://bar" in capsys.readouterr().err


def test_a_folder_of_another_sweep_is_refused_and_left_as_it_was(tmp_path, capsys):
    """One folder holds one sweep: its report summarises one kind over one set of axes."""
    out = tmp_path / "sw"
    first = tmp_path / "first.yaml"
    first.write_text(yaml.safe_dump({"name": "first", "kind": "plan", "scenarios": ["random-5"],
                                     "planners": ["greedy"]}))
    assert main(["sweep", str(first), "--out", str(out), "--workers", "1"]) == 0
    before = (out / "results.sqlite").read_bytes()
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({"name": "other", "kind": "run", "scenarios": ["random-5"],
                                     "planners": ["greedy"], "trials": 1}))
    capsys.readouterr()
    assert main(["sweep", str(other), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "holds sweep 'first' (plan tasks), not 'other' (run)" in err and "resuming" not in err
    assert (out / "results.sqlite").read_bytes() == before
    # the same name with another kind, and another name with the same kind, are other sweeps too
    for name, kind, extra in (("first", "run", {"trials": 1}), ("second", "plan", {})):
        spec = tmp_path / f"{name}-{kind}.yaml"
        spec.write_text(yaml.safe_dump({"name": name, "kind": kind, "scenarios": ["random-5"],
                                        "planners": ["greedy"], **extra}))
        for dry in ([], ["--dry-run"]):  # the dry run says so too
            assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", *dry]) == 2
            assert f"holds sweep 'first' (plan tasks), not '{name}' ({kind})" in capsys.readouterr().err
    assert (out / "results.sqlite").read_bytes() == before
    assert main(["sweep", str(first), "--out", str(out), "--workers", "1"]) == 0  # its own sweep resumes


def test_error_rows_do_not_stop_the_sweep(tmp_path):
    spec = _spec(overrides={"map.random.connected": False, "map.random.obstacle_fraction": 0.4,
                            "sensing.radius_m": 4.0},
                 grid=[{"map.random.n": [8]}, {"map.random.obstacle_fraction": [0.1], "map.random.n": [6]}])
    s = run_sweep(expand(spec), tmp_path, workers=1)
    assert (s.ok, s.error, s.done) == (1, 1, 2)
    rows = _deterministic(tmp_path)
    assert sorted(v[2] for v in rows.values()) == ["error", "ok"]
    # error rows count as finished; --retry-failed reruns them (and records them again)
    assert run_sweep(expand(spec), tmp_path, workers=1).done == 0
    assert run_sweep(expand(spec), tmp_path, workers=1, retry_failed=True).done == 1


def test_the_ledger_and_the_summary_know_every_status_and_only_those(tmp_path):
    task = expand(_spec(grid={"map.random.n": [5]}))[0]
    summary_fields = {f.name for f in dataclasses.fields(SweepSummary)}
    with Ledger(tmp_path / LEDGER_NAME) as led:
        for status in STATUSES:
            assert status in summary_fields  # the driver counts each status in its summary
            led.record(task, {"status": status})
            assert led.finished() == {task.id: status}
        with pytest.raises(sqlite3.IntegrityError, match="CHECK"):
            led.record(task, {"status": "done"})


def test_one_driver_per_folder(tmp_path):
    import fcntl

    tmp_path.mkdir(exist_ok=True)
    fd = os.open(tmp_path / ".driver.lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(GasbenchError, match="another gasbench sweep"):
            run_sweep(expand(_spec()), tmp_path, workers=1)
    finally:
        os.close(fd)


# -- Dask -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=40) as cluster:
        yield cluster


def test_dask_matches_local_exactly(tmp_path, dask_cluster):
    spec = load_spec(SMOKE)
    tasks = expand(spec)
    run_sweep(tasks, tmp_path / "local", workers=2)
    assert main(["sweep", str(SMOKE), "--out", str(tmp_path / "dask"), "--scheduler",
                 dask_cluster.scheduler_address]) == 0
    local, dask = _deterministic(tmp_path / "local"), _deterministic(tmp_path / "dask")
    assert len(local) == len(tasks) and local == dask
    with Ledger(tmp_path / "dask" / LEDGER_NAME, readonly=True) as led:
        workers = {r["worker"] for r in led.rows()}
        assert all("tcp://127.0.0.1" in w for w in workers)
        assert led.sessions()[0]["executor"].startswith("dask tcp://127.0.0.1")


@pytest.mark.slow
def test_run_tasks_match_on_dask(tmp_path, dask_cluster):
    spec = spec_from_dict({"name": "r", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
                           "overrides": {"sensing.radius_m": 4.0}, "seeds": [0, 2], "trials": 2})
    from distributed import Client

    run_sweep(expand(spec), tmp_path / "local", workers=2)
    with Client(dask_cluster.scheduler_address) as client:
        run_sweep(expand(spec), tmp_path / "dask", client.get_executor(pure=False))
    local, dask = _deterministic(tmp_path / "local"), _deterministic(tmp_path / "dask")
    assert local == dask and all(v[2] == "ok" and len(v[4]) == 2 for v in local.values())


@pytest.mark.slow
def test_run_tasks_on_a_multithreaded_dask_worker_match_local(tmp_path):
    # one worker process running two tasks at once: each keeps its own world and plan
    distributed = pytest.importorskip("distributed")
    spec = spec_from_dict({"name": "r", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
                           "grid": {"map.random.seed": [0, 1, 2, 3]}, "trials": 6})
    run_sweep(expand(spec), tmp_path / "local", workers=1)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=True, host="127.0.0.1",
                                  dashboard_address=":0", silence_logs=40) as cluster, \
            distributed.Client(cluster) as client:
        run_sweep(expand(spec), tmp_path / "dask", client.get_executor(pure=False), max_inflight=4)
    local, dask = _deterministic(tmp_path / "local"), _deterministic(tmp_path / "dask")
    assert len(local) == 4 and local == dask and all(v[2] == "ok" for v in local.values())


@pytest.mark.slow
def test_killed_dask_worker_still_completes(tmp_path, dask_cluster):
    from distributed import Client

    tasks = expand(load_spec(_long_spec(tmp_path)))
    killed, kill_one = _killer()

    with Client(dask_cluster.scheduler_address) as client:
        s = run_sweep(tasks, tmp_path / "d", client.get_executor(pure=False), max_inflight=4, on_result=kill_one)
    rows = _deterministic(tmp_path / "d")
    assert killed and set(rows) == {t.id for t in tasks} and s.done == len(tasks)
    assert all(v[2] in ("ok", "error") for v in rows.values())


# -- lost workers and a killed driver ------------------------------------------------------

def _crash_or_run(task):
    """A worker that dies on the task named in GASBENCH_TEST_CRASH, as a segfault would."""
    if task.id == os.environ.get("GASBENCH_TEST_CRASH"):
        time.sleep(0.3)
        os._exit(1)
    time.sleep(1.0)  # the others are still in flight when it dies
    return run_task(task)


class _CrashingPool(cf.ProcessPoolExecutor):
    def submit(self, fn, *args, **kwargs):
        return super().submit(_crash_or_run, *args, **kwargs)


def test_a_crashing_task_does_not_fail_the_tasks_in_flight_with_it(tmp_path, monkeypatch):
    import multiprocessing as mp

    tasks = expand(_spec(grid={"map.random.n": [6], "map.random.seed": {"start": 0, "stop": 3}}))
    monkeypatch.setenv("GASBENCH_TEST_CRASH", tasks[0].id)
    run_sweep(tasks, tmp_path / "c", lambda: _CrashingPool(max_workers=2, mp_context=mp.get_context("spawn")),
              max_inflight=4)
    with Ledger(tmp_path / "c" / LEDGER_NAME, readonly=True) as led:
        rows = {r["task_id"]: r for r in led.rows()}
    assert set(rows) == {t.id for t in tasks}
    crashed = rows.pop(tasks[0].id)
    assert crashed["status"] == "error" and "worker lost" in crashed["error"]
    assert all(r["status"] == "ok" and r["attempts"] == 1 for r in rows.values())


@pytest.mark.slow
def test_killed_local_worker_is_replaced(tmp_path):
    tasks = expand(load_spec(_long_spec(tmp_path)))
    killed, kill_one = _killer()

    s = run_sweep(tasks, tmp_path / "l", workers=2, on_result=kill_one)
    rows = _deterministic(tmp_path / "l")
    assert killed and set(rows) == {t.id for t in tasks}
    assert s.retried >= 1 and all(v[2] == "ok" for v in rows.values())  # in-flight tasks were resubmitted


def _start_driver(spec: Path, out: Path) -> subprocess.Popen:
    # Ctrl-C as a terminal sends it: a job started in the background of a shell without
    # job control (CI under nohup, `cmd &` in a script) inherits SIGINT ignored, and
    # Python keeps it so; the driver under test gets Python's default handler back.
    boot = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "sys.argv = ['gasbench', *sys.argv[1:]]; runpy.run_module('gasbench', run_name='__main__')")
    return subprocess.Popen([sys.executable, "-c", boot, "sweep", str(spec), "--out", str(out),
                             "--workers", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True, cwd=REPO)


def _wait_rows(out: Path, n: int, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if (out / LEDGER_NAME).exists():
            with sqlite3.connect(out / LEDGER_NAME, timeout=10) as con:
                try:
                    if con.execute("SELECT COUNT(*) FROM tasks").fetchone()[0] >= n:
                        return
                except sqlite3.OperationalError:
                    pass
        assert proc.poll() is None, "the driver ended before it could be killed"
        time.sleep(0.1)
    raise AssertionError("no rows appeared")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_killed_driver_resumes_every_task_exactly_once(tmp_path, sig):
    spec = _long_spec(tmp_path)
    tasks = expand(load_spec(spec))
    out = tmp_path / "sweep"
    proc = _start_driver(spec, out)
    try:
        _wait_rows(out, 3, proc)
        os.killpg(proc.pid, sig)                    # the driver and its workers, as Ctrl-C / a crash
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert code == (130 if sig == signal.SIGINT else -signal.SIGKILL)
    with Ledger(out / LEDGER_NAME, readonly=True) as led:
        assert led.con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        before = {r["task_id"]: (r["finished"], r["session"]) for r in led.rows()}
        assert led.sessions()[0]["outcome"] == ("interrupted" if sig == signal.SIGINT else "running")
    assert 3 <= len(before) < len(tasks)
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "2"]) == 0
    with Ledger(out / LEDGER_NAME, readonly=True) as led:
        rows = led.rows()
        after = {r["task_id"]: (r["finished"], r["session"]) for r in rows}
        sessions = led.sessions()
    ids = [r["task_id"] for r in rows]
    assert sorted(ids) == sorted(t.id for t in tasks)           # every task exactly once
    assert all(after[t] == before[t] for t in before)           # finished tasks were not run again
    assert all(r["status"] == "ok" for r in rows)
    assert sessions[0]["outcome"] in ("interrupted", "killed") and sessions[-1]["outcome"] == "done"
    assert sessions[-1]["done"] == len(tasks) - len(before)


def test_spec_round_trips_through_the_ledger_form(tmp_path):
    for name in EXPERIMENTS:
        spec = load_spec(REPO / "experiments" / name)
        again = spec_from_dict(spec.to_dict(), path=spec.path)
        assert again == spec  # also what is not in the ids: timeout_s, description
        assert [t.id for t in expand(again)] == [t.id for t in expand(spec)]
    local = tmp_path / "mine.yaml"
    local.write_text("base: random\nname: mine\nsensing: {radius_m: 3.0}\n")
    (tmp_path / "s.yaml").write_text("kind: plan\nscenarios: [mine.yaml]\nplanners: [greedy]\n")
    spec = load_spec(tmp_path / "s.yaml")
    assert spec.name == "s" and expand(spec)[0].scenario_dict["sensing"]["radius_m"] == 3.0


def test_report_of_a_one_at_a_time_plan_sweep(tmp_path, capsys):
    # two blocks: radius varies with the field of view unset, then the other way round
    spec = spec_from_dict({"name": "oat", "kind": "plan", "scenarios": ["random-6"], "planners": ["greedy"],
                           "grid": [{"sensing.radius_m": [3, 4]}, {"sensing.fov_deg": [90, 180]}]})
    assert run_sweep(expand(spec), tmp_path, workers=1).ok == 4
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    assert (tmp_path / "rep" / "fig7b_time.png").stat().st_size > 0
    from gasbench.report import plot_fig7

    results = pd.read_csv(tmp_path / "rep" / "results.csv")
    block = results[results["sensing.radius_m"].notna()]
    fig = plot_fig7(block, "sensing.radius_m", [], "time_cover_s")
    assert [line.get_xdata().tolist() for line in fig.axes[0].lines] == [[3.0, 4.0]]


def test_report_of_a_plan_sweep_whose_every_task_failed(tmp_path, capsys):
    spec = spec_from_dict({"name": "f", "kind": "plan", "scenarios": ["random"], "planners": ["greedy"],
                           "overrides": {"sensing.radius_m": 4.0, "motion.start": [100.0, 100.0, 0.0]},
                           "grid": {"map.random.n": [4, 8]}})
    assert run_sweep(expand(spec), tmp_path, workers=1).error == 2
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    assert (tmp_path / "rep" / "fig7a_configurations.png").stat().st_size > 0
    assert "error" in capsys.readouterr().out


def test_cli_retry_failed_and_report_without_figures(tmp_path, capsys):
    spec = tmp_path / "f.yaml"
    spec.write_text("name: f\nkind: plan\nscenarios: [random]\nplanners: [greedy]\n"
                    "overrides: {sensing.radius_m: 4.0, motion.start: [100.0, 100.0, 0.0]}\n"
                    "grid: {map.random.n: [4, 8]}\n")
    out = tmp_path / "o"
    main(["sweep", str(spec), "--out", str(out), "--workers", "1"])
    capsys.readouterr()
    main(["sweep", "--resume", str(out)])
    assert "0 task(s) run" in capsys.readouterr().out  # failures are kept, not rerun
    main(["sweep", "--resume", str(out), "--retry-failed"])
    assert "2 task(s) run" in capsys.readouterr().out
    assert main(["report", str(out), "--out", str(tmp_path / "rep"), "--no-figures"]) == 0
    written = {f.name for f in (tmp_path / "rep").iterdir()}
    assert "results.csv" in written and not any(name.endswith(".png") for name in written)


def test_run_sweep_report_draws_detection_figures(tmp_path, capsys):
    spec = spec_from_dict({"name": "r", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
                           "overrides": {"sensing.radius_m": 4.0},
                           "grid": [{"sensor.threshold_ppm_m": [500, 2000]}, {"gas.wind.speed_m_s": [[1.0, 1.0]]}],
                           "seeds": [0], "trials": 1})
    s = run_sweep(expand(spec), tmp_path, workers=1)
    assert s.ok == 3
    # leaks below the sensor's limit: never more than there are, more at a higher threshold
    rows = list(_deterministic(tmp_path).values())
    assert all(0 <= m["below_limit"] <= m["sources"] for _, m, *_ in rows)
    by_thr = {p.get("sensor.threshold_ppm_m"): m["below_limit"] for p, m, *_ in rows}
    assert by_thr[500] <= by_thr[2000]
    assert main(["report", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "detection_rate" in text and "## random-8, greedy" in text
    assert (tmp_path / "detection_sensor_threshold_ppm_m.png").stat().st_size > 0
    # the detection-rate panel also draws the share of leaks above the sensor's limit (detectable on their own gas)
    from gasbench.report import plot_detection

    results = pd.read_csv(tmp_path / "results.csv")
    fig = plot_detection(results, "sensor.threshold_ppm_m")
    shares = [line for line in fig.axes[0].lines if "detectable on their own gas" in str(line.get_label())]
    assert len(shares) == 1
    assert shares[0].get_ydata().tolist() == [1 - by_thr[500] / 2, 1 - by_thr[2000] / 2]
    assert not (tmp_path / "detection_gas_wind_speed_m_s.png").exists()   # one value: nothing to plot

    trials = pd.read_csv(tmp_path / "trials.csv")
    assert len(trials) == 3 and (tmp_path / "table1.md").exists()


def test_fig7b_panels_count_exact_runs_at_the_time_limit():
    """Each Fig. 7(b) panel says how many of its exact runs stopped at the time limit, so
    a reader knows which exact times are limits rather than proofs."""
    from gasbench.report import plot_fig7

    rows = []
    for r in (15, 30):
        for n in (5, 10):
            for seed in range(3):
                for planner in ("conv-spp", "exact", "greedy"):
                    limited = planner == "exact" and r == 30 and n == 10 and seed < 2
                    rows.append({"status": "ok", "planner": planner, "map.random.n": n, "sensing.radius_m": r,
                                 "map.random.seed": seed, "time_cover_s": 60.0 if limited else 0.1,
                                 "configurations": 5, "lower_bound_configurations": 4.2,
                                 "cover_status": "time_limit" if limited else "optimal"})
    fig = plot_fig7(pd.DataFrame(rows), "map.random.n", ["sensing.radius_m"], metric="time_cover_s")
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible()]
    assert titles == ["r = 15  (exact: 0/6 at time limit)", "r = 30  (exact: 2/6 at time limit)"]


def test_fig7_draws_the_per_size_mean_bound_and_band_of_each_panel():
    # Two panels (r = 15, 30), three planners, two maps per size; exact hits its limit once.
    rows = []
    for r in (15, 30):
        for n in (5, 10):
            for seed in (0, 1):
                base = {"sensing.radius_m": r, "map.random.n": n, "status": "ok", "seed": seed}
                rows.append({**base, "planner": "conv-spp", "configurations": n + seed + r // 15,
                             "lower_bound_configurations": n - 0.5 + seed, "time_cover_s": 0.1 * n + seed,
                             "cover_status": "optimal"})
                rows.append({**base, "planner": "greedy", "configurations": n + 2 + seed,
                             "lower_bound_configurations": float("nan"), "time_cover_s": 0.01 * n,
                             "cover_status": "feasible"})
                rows.append({**base, "planner": "exact", "configurations": n + seed,
                             "lower_bound_configurations": n - 0.25, "time_cover_s": 1.0 + n + seed,
                             "cover_status": "time_limit" if (r, n, seed) == (30, 10, 1) else "optimal"})
    rows.append({"sensing.radius_m": 30, "map.random.n": 10, "status": "error", "seed": 2, "planner": "greedy"})
    df = pd.DataFrame(rows)
    from gasbench.report import plot_fig7

    fig_a = plot_fig7(df, "map.random.n", ["sensing.radius_m"], "configurations")
    ax15, ax30 = fig_a.axes[:2]
    lines = {line.get_label(): line for line in ax30.lines}
    assert list(lines) == ["lower bound (LP)", "conv-SPP", "exact (ILP)", "greedy"]  # paper's legend order
    assert lines["lower bound (LP)"].get_ydata().tolist() == [5.0, 10.0]   # conv-SPP's LP bound, mean of 2 maps
    assert lines["conv-SPP"].get_ydata().tolist() == [7.5, 12.5]
    assert lines["exact (ILP)"].get_ydata().tolist() == [5.5, 10.5]
    assert lines["greedy"].get_xdata().tolist() == [5, 10]
    assert {line.get_label(): line.get_ydata().tolist() for line in ax15.lines}["conv-SPP"] == [6.5, 11.5]
    # where conv-SPP finds the optimum its line lies on exact's: exact is wider, hollow and beneath
    conv, exact = lines["conv-SPP"], lines["exact (ILP)"]
    assert exact.get_zorder() < conv.get_zorder() and exact.get_linewidth() > 2 * conv.get_linewidth()
    assert exact.get_markerfacecolor() == "none" and exact.get_markersize() > conv.get_markersize()
    assert "1 task(s) failed" in ax30.get_title() and "failed" not in ax15.get_title()

    fig_b = plot_fig7(df, "map.random.n", ["sensing.radius_m"], "time_cover_s")
    ax30 = fig_b.axes[1]
    assert ax30.get_yscale() == "log"
    assert "exact: 1/4 at time limit" in ax30.get_title()
    band = ax30.collections[0].get_paths()[0].vertices  # conv-SPP's min-max band
    assert band[:, 1].min() == pytest.approx(0.5) and band[:, 1].max() == pytest.approx(2.0)
    assert [line.get_label() for line in ax30.lines] == ["conv-SPP", "exact (ILP)", "greedy"]  # no bound on (b)


def test_fig7_ticks_whole_map_sizes():
    """Sizes 4 and 5 (the smoke sweep's): the size axis has no tick at 4.5 cells."""
    from gasbench.report import plot_fig7

    df = pd.DataFrame([{"map.random.n": n, "planner": "greedy", "status": "ok", "seed": 0,
                        "configurations": n, "time_cover_s": 0.1} for n in (4, 5)])
    ax = plot_fig7(df, "map.random.n", [], "configurations").axes[0]
    lo, hi = ax.get_xlim()
    ticks = [t for t in ax.get_xticks() if lo <= t <= hi]
    assert ticks == [4.0, 5.0]
    # a panel of one size (a one-at-a-time block's) has the one tick, not 7.6, 7.7, ... 8.4
    ax = plot_fig7(df.assign(**{"map.random.n": 8}), "map.random.n", [], "configurations").axes[0]
    lo, hi = ax.get_xlim()
    assert [t for t in ax.get_xticks() if lo <= t <= hi] == [8.0]


# -- bad input: files, ledgers, numbers -------------------------------------------------

def test_a_spec_that_is_a_folder_or_not_utf8_is_a_clear_error(tmp_path, capsys):
    folder = tmp_path / "isdir.yaml"
    folder.mkdir()
    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes("name: caf\xe9\nkind: plan\nscenarios: [random]\n".encode("latin-1"))
    with pytest.raises(GasbenchError, match=rf"{folder}: the sweep spec is a folder, not a file"):
        load_spec(folder)
    with pytest.raises(GasbenchError, match=rf"{latin1}: the sweep spec is not UTF-8 text"):
        load_spec(latin1)
    for bad, message in ((folder, "is a folder"), (latin1, "is not UTF-8")):
        assert main(["sweep", str(bad), "--dry-run"]) == 2
        err = capsys.readouterr().err
        assert str(bad) in err and message in err and "Traceback" not in err


def test_a_map_file_that_is_a_folder_or_not_utf8_is_an_error_row_with_the_clear_message(tmp_path):
    _site(tmp_path / "siteA", "....\n.#..\n....")
    (tmp_path / "isdir.yaml").mkdir()
    (tmp_path / "latin1.yaml").write_bytes("image: caf\xe9.pgm\nresolution: 1\n".encode("latin-1"))
    spec_path = tmp_path / "mixed.yaml"
    spec_path.write_text("name: mixed\nkind: plan\nscenarios: [random-6]\nplanners: [greedy]\n"
                         "overrides: {map.random: null, map.ros: siteA/map.yaml}\n"
                         "grid: {map.ros: [siteA/map.yaml, isdir.yaml, latin1.yaml]}\n")
    with cf.ThreadPoolExecutor(1) as ex:
        s = run_sweep(expand(load_spec(spec_path)), tmp_path / "out", ex)
    assert (s.ok, s.error) == (1, 2)  # the bad maps are recorded, the good one still ran
    rows = {p["map.ros"]: (status, error) for p, _, status, error, _ in _deterministic(tmp_path / "out").values()}
    assert rows["siteA/map.yaml"] == ("ok", "")
    for name, message in (("isdir.yaml", "is a folder"), ("latin1.yaml", "is not UTF-8")):
        status, error = rows[name]
        # the GasbenchError's own message: the file and what is wrong, no type name or code location
        assert status == "error" and error.startswith(str((tmp_path / name).resolve())), error
        assert message in error and "Error:" not in error and "(at " not in error, error


def test_a_crash_in_a_task_still_names_the_exception_and_where(monkeypatch):
    import gasbench.pipeline

    def boom(*a, **k):
        raise KeyError("oops")

    monkeypatch.setattr(gasbench.pipeline, "plan_scenario", boom)
    row = run_task(expand(_spec())[0])
    assert row["status"] == "error" and row["error"].startswith("KeyError: 'oops' (at test_sweep.py:")


def _written(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.parent.iterdir()) if p.is_file()}


@pytest.mark.parametrize("content", [b"garbage\n", b"", "sqlite"], ids=["garbage", "empty", "foreign-sqlite"])
def test_a_corrupt_ledger_is_a_clear_error_and_left_untouched(tmp_path, capsys, content):
    out = tmp_path / "runs"
    out.mkdir()
    ledger = out / LEDGER_NAME
    if content == "sqlite":  # another program's database
        con = sqlite3.connect(ledger)
        con.execute("CREATE TABLE other (x)")
        con.commit()
        con.close()
    else:
        ledger.write_bytes(content)
    before = _written(ledger)
    spec_path = tmp_path / "ok.yaml"
    spec_path.write_text(yaml.safe_dump(_spec().to_dict()))
    message = f"{ledger} is not a gasbench sweep ledger (SQLite)"
    with pytest.raises(GasbenchError, match=re.escape(message)):
        Ledger(ledger, readonly=True)
    if content:  # an empty file is an empty SQLite database: a new ledger may be made in it
        with pytest.raises(GasbenchError, match=re.escape(message)):
            Ledger(ledger)
    for argv in (["report", str(out)], ["sweep", str(spec_path), "--out", str(out)], ["sweep", "--resume", str(out)]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, (argv, err)
    assert _written(ledger) == before  # nothing overwritten, no journal left beside it


def test_a_ledger_that_is_a_folder_is_a_clear_error(tmp_path, capsys):
    (tmp_path / LEDGER_NAME).mkdir()
    for readonly in (True, False):
        with pytest.raises(GasbenchError, match=rf"{tmp_path / LEDGER_NAME}: the sweep ledger is a folder"):
            Ledger(tmp_path / LEDGER_NAME, readonly=readonly)
    assert main(["report", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


@pytest.mark.parametrize(("change", "message"), [
    ({"timeout_s": math.inf}, "timeout_s = inf is not allowed; expected a finite number of seconds > 0"),
    ({"timeout_s": math.nan}, "timeout_s = nan is not allowed"),
    ({"time_limit_s": math.inf}, "time_limit_s = inf is not allowed"),
    ({"time_limit_s": 10**400}, "time_limit_s = 1000"),
    ({"grid": {"sensing.radius_m": {"start": 1, "stop": math.nan}}}, "'sensing.radius_m': range stop = nan"),
    ({"grid": {"sensing.radius_m": {"start": 1, "stop": math.inf}}}, "'sensing.radius_m': range stop = inf"),
    ({"grid": {"sensing.radius_m": {"start": -math.inf, "stop": 3}}}, "range start = -inf"),
    ({"grid": {"sensing.radius_m": {"start": 1, "stop": 3, "step": math.inf}}}, "range step = inf"),
    ({"grid": {"sensing.radius_m": {"start": 1, "stop": 10**400}}}, "range stop = 1000"),
    ({"grid": {"sensing.radius_m": [3, math.inf]}}, "grid 'sensing.radius_m' holds the value inf"),
    ({"grid": {"sensing.ground_ranges_m": [[2.0, math.nan]]}}, "grid 'sensing.ground_ranges_m' holds the value nan"),
])
def test_non_finite_numbers_in_a_spec_are_refused(change, message):
    with pytest.raises(GasbenchError, match=re.escape(message)):
        _spec(**change)


def test_non_finite_numbers_from_yaml_and_the_command_line_are_refused(tmp_path, capsys):
    for text, message in (("timeout_s: .inf", "timeout_s = inf is not allowed"),
                          ("grid: {sensing.radius_m: {start: 1, stop: .nan}}", "range stop = nan is not allowed")):
        spec_path = tmp_path / "s.yaml"
        spec_path.write_text(f"kind: plan\nscenarios: [random]\n{text}\n")
        assert main(["sweep", str(spec_path), "--dry-run"]) == 2
        err = capsys.readouterr().err
        assert f"{spec_path}: " in err and message in err
    # a flag's message is worded as gasbench plan and compare word their --time-limit
    for flag, value in (("--timeout", "inf"), ("--timeout", "nan"), ("--time-limit", "inf"), ("--timeout", "0")):
        assert main(["sweep", str(SMOKE), "--dry-run", flag, value]) == 2
        assert f"{flag} must be a finite number of seconds > 0, got {float(value)!r}" in capsys.readouterr().err
    for command in (["plan", "random-6"], ["compare", "random-6", "--trials", "1"]):
        assert main([*command, "--time-limit", "inf"]) == 2
        assert "--time-limit must be a finite number of seconds > 0, got inf" in capsys.readouterr().err


def test_a_timeout_longer_than_the_platform_timer_still_runs_the_task():
    import dataclasses

    row = run_task(dataclasses.replace(expand(_spec())[0], timeout_s=1e12))
    assert row["status"] == "ok", row["error"]


def test_a_grid_range_of_millions_of_values_is_refused():
    spec = {"name": "huge", "kind": "plan", "scenarios": ["random-6"], "planners": ["greedy"],
            "grid": {"sensing.radius_m": {"start": 1, "stop": 1e8, "step": 1}}}
    with pytest.raises(GasbenchError, match=r"has 100000000 values; at most 100000"):
        spec_from_dict(spec)


def test_an_unknown_scenario_in_a_spec_names_the_spec(tmp_path, capsys):
    spec = tmp_path / "typo.yaml"
    spec.write_text(yaml.safe_dump({"name": "typo", "kind": "plan", "scenarios": ["indor"], "planners": ["greedy"]}))
    assert main(["sweep", str(spec), "--dry-run"]) == 2
    assert f"{spec}: scenarios: unknown scenario 'indor' (did you mean 'indoor'?)" in capsys.readouterr().err


# -- report: partial failures, scenarios, swept nulls, unwritable folders ----------------

def _report(tmp_path: Path, spec: dict) -> tuple[Path, pd.DataFrame]:
    """Run ``spec`` into ``tmp_path/sweep``, report it to ``tmp_path/rep``; (rep, summary.csv)."""
    run_sweep(expand(spec_from_dict(spec)), tmp_path / "sweep", workers=1)
    assert main(["report", str(tmp_path / "sweep"), "--out", str(tmp_path / "rep")]) == 0
    return tmp_path / "rep", pd.read_csv(tmp_path / "rep" / "summary.csv", keep_default_na=False,
                                         na_values=[""])


def test_report_keeps_a_run_task_some_of_whose_trials_failed(tmp_path, capsys):
    # 4 leaks 4.5 m apart do not fit on one of the 4 maps: that trial fails, its task is an
    # error row with the other 3 trials' metrics; a start off the map fails a whole task
    rep, summary = _report(tmp_path, {
        "name": "partial", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
        "overrides": {"sensing.radius_m": 4.0, "gas.sources.count": 4}, "seeds": [0], "trials": 4,
        "grid": [{"gas.sources.min_spacing_m": [4.0, 4.5]}, {"motion.start": [[100.0, 100.0, 0.0]]}]})
    results = pd.read_csv(rep / "results.csv")
    assert sorted(results["status"]) == ["error", "error", "ok"]
    rows = {r["gas.sources.min_spacing_m"]: r for r in summary.to_dict("records")}
    part = rows["4.5"]
    assert (part["tasks"], part["failed"], part["trials_ok"], part["trials_failed"]) == (1, 0, 3, 1)
    assert part["sources"] == 12 and part["detection_rate"] == part["detected"] / 12
    assert part["fn_per_trial"] == pytest.approx(part["false_negatives"] / 3)
    whole = rows["·"]  # the task whose plan failed: counted, out of the means
    assert (whole["tasks"], whole["failed"], whole["trials_failed"]) == (1, 1, 0) and math.isnan(whole["sources"])
    assert "1 kept in the summary with the trials that finished" in capsys.readouterr().out
    from gasbench.report import plot_detection

    fig = plot_detection(results, "gas.sources.min_spacing_m")
    assert fig.axes[0].lines[0].get_xdata().tolist() == [4.0, 4.5]  # the partial task is a point
    assert "3–4 trial(s) per point, 1 trial(s) failed" in fig.get_suptitle()


def test_report_figures_keep_scenarios_apart(tmp_path):
    # random-8, and the same map with a sensor that never reads positive: pooled, the
    # two would draw one line halfway between them
    deaf = tmp_path / "deaf.yaml"
    deaf.write_text("base: random\nmap: {random: {n: 8}}\nsensor: {threshold_ppm_m: 1000000000.0}\n")
    rep, summary = _report(tmp_path, {
        "name": "two", "kind": "run", "scenarios": ["random-8", str(deaf)], "planners": ["greedy"],
        "overrides": {"sensing.radius_m": 4.0}, "seeds": [0], "trials": 2,
        "grid": {"gas.wind.speed_m_s": [[0.1, 0.1], [0.2, 0.2]]}})
    assert (rep / "detection_gas_wind_speed_m_s.png").stat().st_size > 0
    from gasbench.report import plot_detection, plot_fig7

    fig = plot_detection(pd.read_csv(rep / "results.csv"), "gas.wind.speed_m_s")
    drawn = {line.get_label(): line.get_ydata().tolist() for line in fig.axes[0].lines
             if "own gas" not in str(line.get_label())}
    expected = {f"greedy, {sc}": sub.sort_values("gas.wind.speed_m_s")["detection_rate"].tolist()
                for sc, sub in summary.groupby("scenario")}
    assert drawn == expected
    assert expected["greedy, deaf"] == [0.0, 0.0] and min(expected["greedy, random-8"]) > 0
    # Fig. 7: a panel per scenario
    rows = [{"scenario": sc, "planner": "greedy", "status": "ok", "map.random.n": n, "configurations": n * k,
             "time_cover_s": 0.1} for sc, k in (("a", 1), ("b", 2)) for n in (5, 10)]
    fig = plot_fig7(pd.DataFrame(rows), "map.random.n", [])
    panels = {ax.get_title(): ax.lines[0].get_ydata().tolist() for ax in fig.axes if ax.get_visible()}
    assert panels == {"scenario = a": [5, 10], "scenario = b": [10, 20]}


def test_fig7_panel_titles_of_a_one_at_a_time_grid_read_as_the_summary(tmp_path):
    # whole degrees in one block, unset in the other: φ = 90°, not 'φ [°] = 90' (an Int64
    # column's numpy integers) nor '<NA>' / 'nan°' for the block that leaves it unset
    _, summary = _report(tmp_path, {
        "name": "oat", "kind": "plan", "scenarios": ["random"], "planners": ["greedy"],
        "overrides": {"sensing.radius_m": 4.0},
        "grid": [{"map.random.n": [4, 6], "sensing.fov_deg": [90, 180]}, {"map.random.n": [4, 6]}]})
    assert sorted(summary["sensing.fov_deg"].astype(str).unique()) == ["180", "90", "·"]
    from gasbench.report import load_results, plot_fig7

    df, _ = load_results(tmp_path / "sweep")
    fig = plot_fig7(df, "map.random.n", ["sensing.fov_deg"])
    titles = sorted(ax.get_title() for ax in fig.axes if ax.get_visible())
    assert titles == sorted(["φ = 90°", "φ = 180°", "φ [°] = ·"])


def test_a_swept_null_is_its_own_condition(tmp_path):
    rep, summary = _report(tmp_path, {
        "name": "aim", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
        "overrides": {"sensing.radius_m": 4.0}, "seeds": [0], "trials": 1,
        "grid": [{"sensing.aim_height_m": [None, 0.5]}, {"sensor.threshold_ppm_m": [500]}]})
    conds = summary[["sensing.aim_height_m", "sensor.threshold_ppm_m"]].astype(str).values.tolist()
    assert sorted(conds) == sorted([["none", "·"], ["0.5", "·"], ["·", "500"]])  # 500 as given, not 500.0
    trials = pd.read_csv(rep / "trials.csv", dtype=str, keep_default_na=False)
    assert sorted(trials["sensor.threshold_ppm_m"]) == ["", "", "500"]  # trials.csv too, not 500.0
    assert (rep / "detection_sensing_aim_height_m.png").stat().st_size > 0
    from gasbench.report import plot_detection

    fig = plot_detection(pd.read_csv(rep / "results.csv", keep_default_na=False, na_values=[""]),
                         "sensing.aim_height_m")
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["none", "0.5"]


def test_every_file_a_run_report_writes_is_named_in_the_report_doc(tmp_path):
    import gasbench.report

    rep, _ = _report(tmp_path, {
        "name": "doc", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
        "overrides": {"sensing.radius_m": 4.0}, "seeds": [0], "trials": 1,
        "grid": {"sensor.threshold_ppm_m": [500, 1000]}})
    written = sorted(p.name for p in rep.iterdir())
    assert written == ["detection_sensor_threshold_ppm_m.png", "results.csv", "summary.csv", "table1.md",
                       "trials.csv"]
    doc = gasbench.report.__doc__
    assert all(f"``{name}``" in doc for name in written if not name.startswith("detection_"))
    assert "``detection_<key>.png``" in doc


def test_a_report_folder_that_cannot_be_written_is_one_clear_line(tmp_path, capsys):
    assert run_sweep(expand(_spec(grid={"map.random.n": [5]})), tmp_path / "sweep", workers=1).ok == 1
    blocked = tmp_path / "rep"
    (blocked / "summary.csv").mkdir(parents=True)  # a folder where the report writes a file
    assert main(["report", str(tmp_path / "sweep"), "--out", str(blocked)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"cannot write {blocked / 'summary.csv'}: " in err
    if Path("/proc/self").is_dir():  # Linux: a folder that exists but holds no new files
        assert main(["report", str(tmp_path / "sweep"), "--out", "/proc"]) == 2
        err = capsys.readouterr().err
        assert err == ("gasbench report: error: cannot write /proc/results.csv: No such file or directory; "
                       "choose another --out\n")


def test_detection_lines_missing_a_category_keep_its_place():
    """Categorical x: every line puts a value at the same place, also when it lacks one."""
    from gasbench.report import plot_detection

    rows = [{"scenario": "s", "planner": p, "status": "ok", "aim": v, "sources": 4, "detected": 4,
             "false_positives": 0, "false_negatives": 0, "trials_ok": 1}
            for p, values in (("greedy", ("low", "mid", "high")), ("random", ("low", "high"))) for v in values]
    fig = plot_detection(pd.DataFrame(rows), "aim")
    xs = {line.get_label(): line.get_xdata().tolist() for line in fig.axes[0].lines}
    assert xs == {"greedy": [0.0, 1.0, 2.0], "random": [0.0, 2.0]}
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["low", "mid", "high"]


def test_a_swept_trial_seed_is_a_replicate_not_a_condition(tmp_path):
    rep, summary = _report(tmp_path, {
        "name": "ts", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
        "overrides": {"sensing.radius_m": 4.0, "trials.count": 1},
        "grid": {"trials.seed": [0, 1, 2], "sensor.threshold_ppm_m": [500, 1000]}})
    assert "trials.seed" not in summary.columns and summary["tasks"].tolist() == [3, 3]
    assert summary["trials_ok"].tolist() == [3, 3]
    assert not (rep / "detection_trials_seed.png").exists()


def test_detection_lines_do_not_pool_the_other_swept_conditions():
    """A product grid: a line per value of the other condition, each its own detections."""
    from gasbench.report import plot_detection

    rows = [{"scenario": "s", "planner": "greedy", "status": "ok", "thr": thr, "noise": noise,
             "sources": 4, "detected": det, "false_positives": 0, "false_negatives": 4 - det, "trials_ok": 1}
            for thr, noise, det in ((300, 0, 4), (5000, 0, 0), (300, 2000, 4), (5000, 2000, 4))]
    fig = plot_detection(pd.DataFrame(rows), "thr", others=["noise"])
    rates = {line.get_label(): line.get_ydata().tolist() for line in fig.axes[0].lines}
    assert rates == {"greedy, noise = 0": [1.0, 0.0], "greedy, noise = 2000": [1.0, 1.0]}
    assert "1 trial(s) per point" in fig.get_suptitle()


def test_table1_headings_name_the_swept_values(tmp_path):
    rep, _ = _report(tmp_path, {
        "name": "heads", "kind": "run", "scenarios": ["random-8"], "planners": ["greedy"],
        "overrides": {"sensing.radius_m": 4.0}, "seeds": [0], "trials": 1,
        "grid": {"sensor.threshold_ppm_m": [500, 1000]}})
    heads = [line for line in (rep / "table1.md").read_text().splitlines() if line.startswith("## ")]
    assert heads == ["## random-8, greedy, threshold [ppm·m] = 500, seeds 0..0",
                     "## random-8, greedy, threshold [ppm·m] = 1000, seeds 0..0"]


def test_a_task_that_calls_sys_exit_is_an_error_row_and_the_sweep_goes_on(tmp_path, monkeypatch):
    import gasbench.pipeline

    real = gasbench.pipeline.plan_scenario

    def exits_on_six(scenario, **kw):
        if scenario.map.random.n == 6:
            raise SystemExit(3)
        return real(scenario, **kw)

    monkeypatch.setattr(gasbench.pipeline, "plan_scenario", exits_on_six)
    with cf.ThreadPoolExecutor(1) as ex:
        s = run_sweep(expand(_spec(grid={"map.random.n": [5, 6, 7]})), tmp_path, ex)
    assert (s.ok, s.error) == (2, 1)
    rows = {r["params"]["map.random.n"]: r for r in Ledger(tmp_path / LEDGER_NAME, readonly=True).rows()}
    assert rows[6]["status"] == "error" and rows[6]["error"].startswith("SystemExit: 3")
    assert rows[7]["status"] == "ok"


def test_resume_and_another_out_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "smoke"
    assert main(["sweep", str(SMOKE), "--out", str(out), "--max-tasks", "1", "--workers", "1"]) == 0
    capsys.readouterr()
    assert main(["sweep", "--resume", str(out), "--out", str(tmp_path / "elsewhere"), "--dry-run"]) == 2
    assert "name two folders; a resumed sweep goes on in its own folder" in capsys.readouterr().err
    assert main(["sweep", "--resume", str(out), "--out", str(out), "--dry-run"]) == 0


def test_a_specs_overrides_and_its_grid_are_one_change(tmp_path):
    # the overrides' pipes belong to the grid's map: applied one after the other, the grid's
    # map.ros dropped them and indoor's pipes_only refused the task
    assert main(["inspect", "random-8", "--save-grid", str(tmp_path)]) == 0
    (tmp_path / "p.yaml").write_text("pipes:\n  - [[0.5, 0.5], [3.5, 0.5]]\n")
    spec = spec_from_dict({"name": "site", "kind": "plan", "scenarios": ["indoor"], "planners": ["greedy"],
                           "overrides": {"map.pipes": str(tmp_path / "p.yaml"), "map.cell_size_m": 1.0},
                           "grid": {"map.ros": [str(tmp_path / "grid.yaml")]}})
    (task,) = expand(spec)
    assert task.scenario_dict["map"]["pipes"] == str(tmp_path / "p.yaml")
    assert task.scenario_dict["map"]["ros"] == str(tmp_path / "grid.yaml")


def test_a_report_is_of_the_latest_run_sweep_call_and_says_when_it_cannot_tell(tmp_path, capsys):
    from gasbench.report import write_report

    run_sweep(expand(_spec(grid={"map.random.n": [5]})), tmp_path, workers=1)
    run_sweep(expand(_spec(grid={"map.random.n": [6]})), tmp_path, workers=1)  # the library path, no CLI
    rep = write_report(tmp_path, figures=False)
    assert rep.results["map.random.n"].tolist() == [6]
    assert "left out: 1 recorded task(s) of earlier specs" in rep.text
    assert " over 1 session(s) " in rep.text  # the session that ran the reported task, not both
    # the latest call's swept keys too, over what an earlier one (here: written by hand) left:
    # another grid's values are conditions, not pooled
    with Ledger(tmp_path / LEDGER_NAME) as led:
        led.set_meta("swept", ["map.random.n"])
    run_sweep(expand(_spec(grid={"map.random.n": [6], "sensing.fov_deg": [60, 120]})), tmp_path, workers=1)
    rep = write_report(tmp_path, figures=False)
    assert sorted(rep.summary["sensing.fov_deg"]) == [60, 120]
    # a ledger from before task ids were kept: every row, and a line that says so
    import sqlite3

    con = sqlite3.connect(tmp_path / LEDGER_NAME)
    with con:
        con.execute("DELETE FROM meta WHERE key = 'task_ids'")
    con.close()
    rep = write_report(tmp_path, figures=False)
    assert sorted(rep.results["map.random.n"]) == [5, 6, 6, 6]
    assert "every recorded task is reported: this ledger (from an older gasbench)" in rep.text


# -- the summary's numbers, on hand-made results ------------------------------------------

def test_plan_summary_means_over_replicates_and_counts_time_limits_and_failures():
    from gasbench.report import summarize

    rows = [{"kind": "plan", "scenario": "random", "planner": "greedy", "status": "ok", "map.random.n": 5,
             "map.random.seed": s, "configurations": k, "time_cover_s": t} for s, k, t in ((0, 3, 0.1), (1, 5, 0.3),
                                                                                          (2, 4, 0.2))]
    rows += [{"kind": "plan", "scenario": "random", "planner": "exact", "status": "ok", "map.random.n": 5,
              "map.random.seed": s, "configurations": 3, "time_cover_s": 1.0, "cover_status": st}
             for s, st in ((0, "time_limit"), (1, "optimal"), (2, "optimal"))]
    rows.append({"kind": "plan", "scenario": "random", "planner": "exact", "status": "error", "map.random.n": 5,
                 "map.random.seed": 3})
    out = summarize(pd.DataFrame(rows), ["map.random.n", "map.random.seed"]).set_index("planner")
    assert out.index.tolist() == ["exact", "greedy"] and "map.random.seed" not in out.columns
    assert out.loc["greedy", ["tasks", "failed", "configurations"]].tolist() == [3, 0, 4.0]
    assert out.loc["greedy", "cover_s_mean"] == pytest.approx(0.2) and out.loc["greedy", "cover_s_max"] == 0.3
    assert out.loc["exact", ["tasks", "failed", "time_limited"]].tolist() == [4, 1, 1]


def test_run_summary_rates_are_per_source_and_per_finished_trial():
    from gasbench.report import summarize

    base = {"kind": "run", "scenario": "random-8", "planner": "greedy", "sensor.threshold_ppm_m": 500, "trials": 2}
    rows = [{**base, "status": "ok", "trials_ok": 2, "sources": 4, "detected": 3, "false_positives": 1,
             "false_negatives": 1, "run_mission_time_s": 100.0},
            {**base, "status": "ok", "trials_ok": 2, "sources": 4, "detected": 4, "false_positives": 0,
             "false_negatives": 0, "run_mission_time_s": 200.0},
            {**base, "status": "error", "trials_ok": 0}]  # every trial failed: no results, out of the means
    (out,) = summarize(pd.DataFrame(rows), ["sensor.threshold_ppm_m"]).to_dict("records")
    assert (out["tasks"], out["failed"], out["trials_ok"], out["trials_failed"]) == (3, 1, 4, 2)
    assert (out["sources"], out["detected"], out["detection_rate"]) == (8, 7, 7 / 8)
    assert (out["fp_per_trial"], out["fn_per_trial"]) == (1 / 4, 1 / 4)
    assert out["mission_time_s"] == 150.0


def test_report_text_counts_every_status_and_lists_each_task_without_results(tmp_path):
    from gasbench.report import write_report

    tasks = expand(_spec(grid={"map.random.n": [5, 6, 7]}))
    with Ledger(tmp_path / LEDGER_NAME) as led:
        led.set_meta("task_ids", [t.id for t in tasks])  # the latest spec's: every row, none left out
        led.set_meta("tasks", len(tasks))
        for t, status in zip(tasks, ("ok", "error", "timeout"), strict=True):
            led.record(t, {"status": status, "error": "" if status == "ok" else f"{status}: boom",
                           "metrics": {"configurations": 4} if status == "ok" else {}, "duration_s": 1.0})
    rep = write_report(tmp_path, figures=False)
    lines = rep.text.splitlines()
    assert lines[0] == "sweep t (plan): 3 of 3 task(s) recorded: 1 error, 1 ok, 1 timeout"
    assert lines[1].startswith("wall time") and "left out" not in rep.text and "older gasbench" not in rep.text
    assert rep.summary[["map.random.n", "tasks", "failed"]].values.tolist() == [[5, 1, 0], [6, 1, 1], [7, 1, 1]]
    assert "failed tasks (2):" in lines
    assert f"  {tasks[2].id} greedy [timeout] timeout: boom" in lines


@pytest.mark.parametrize("n_tasks", [6, 7])
def test_table1_is_written_for_run_sweeps_of_at_most_6_tasks(tmp_path, n_tasks):
    from gasbench.report import write_report

    thresholds = [500 + 100 * k for k in range(n_tasks)]
    tasks = expand(_spec(kind="run", scenarios=["random-8"], seeds=[0], trials=1,
                         grid={"sensor.threshold_ppm_m": thresholds}))
    trial = {"status": "ok", "sources": 1, "detected": 1, "false_positives": 0, "false_negatives": 0}
    with Ledger(tmp_path / LEDGER_NAME) as led:
        led.set_meta("task_ids", [t.id for t in tasks])
        for t in tasks:
            led.record(t, {"status": "ok", "metrics": {"trials": 1, "trials_ok": 1, "sources": 1, "detected": 1,
                                                       "false_positives": 0, "false_negatives": 0},
                           "trials": [{**trial, "seed": t.seed}], "duration_s": 1.0})
    rep = write_report(tmp_path, figures=False)
    assert (tmp_path / "trials.csv").is_file()
    if n_tasks == 6:
        heads = [line for line in (tmp_path / "table1.md").read_text().splitlines() if line.startswith("## ")]
        assert len(heads) == 6 and heads[-1] == "## random-8, greedy, threshold [ppm·m] = 1000, seeds 0..0"
        assert rep.text.count("Detection rate: 1/1 sources (100.0%)") == 6
    else:  # a table per task would bury the summary
        assert not (tmp_path / "table1.md").exists() and "Detection rate" not in rep.text
