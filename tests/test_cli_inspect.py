"""`gasbench inspect` and `gasbench scenarios` as a user runs them."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from gasbench.cli import main
from gasbench.grid import load_ros_map


def test_inspect_indoor_prints_counts(capsys):
    assert main(["inspect", "indoor"]) == 0
    out = capsys.readouterr().out
    assert "1126 free" in out and "candidates    4504" in out and "nnz(V)" in out


def test_inspect_reports_unreachable_cells_that_planning_refuses(capsys):
    # at 1 m cells the indoor map's narrow doors close: 25 free cells in 3 regions are cut off
    assert main(["inspect", "indoor", "--cell", "1.0"]) == 0
    out = capsys.readouterr().out
    assert ("free regions  4 (4-connected); 25 free cell(s) cannot be reached from the start, planning "
            "refuses them") in out and "candidates" in out
    assert main(["inspect", "indoor", "--cell", "1.0", "--exclude-unreachable"]) == 0
    assert "25 free cell(s) cannot be reached from the start, excluded from the plan" in capsys.readouterr().out
    assert main(["plan", "indoor", "--cell", "1.0"]) == 2
    assert "25 free cell(s) in 3 region(s) cannot be reached from the start" in capsys.readouterr().err


def test_inspect_with_excluded_cells_counts_the_grid_planning_uses(tmp_path, capsys):
    # map.unreachable: exclude leaves the 25 cut-off cells out of the plan (227 - 25 = 202
    # free); inspect's counts, candidates and saved grid are those planning sees
    args = ["indoor", "--cell", "1.0", "--exclude-unreachable"]
    assert main(["inspect", *args, "--save-grid", str(tmp_path / "g")]) == 0
    out = capsys.readouterr().out
    assert "cells         202 free" in out and "candidates    808\n" in out
    assert load_ros_map(tmp_path / "g" / "grid.yaml").n_free == 202
    with pytest.warns(UserWarning, match=r"excluding 25 unreachable free cell\(s\) in 3 region\(s\)"):
        assert main(["plan", *args]) == 0
    out = capsys.readouterr().out
    assert "free cells      202" in out and "candidates      808 " in out


def test_inspect_saves_grid_and_visibility(tmp_path, capsys):
    npz = tmp_path / "v.npz"
    assert main(["inspect", "random-10", "--save-grid", str(tmp_path / "g"), "--save-visibility", str(npz)]) == 0
    grid = load_ros_map(tmp_path / "g" / "grid.yaml")
    assert grid.shape == (10, 10) and grid.n_occupied == 10
    data = np.load(npz)
    assert data["V_shape"].tolist() == [grid.n_free, grid.n_free * 4]
    assert data["candidate_row"].size == grid.n_free * 4
    assert np.allclose(np.unique(data["candidate_heading_rad"]), np.arange(4) * np.pi / 2)


def test_inspect_real_map_with_flags(shared_maps, capsys):
    assert main(["inspect", "--map", str(shared_maps / "warehouse.yaml"), "--cell", "0.5",
                 "--radius", "10", "--fov", "90"]) == 0
    assert "101 rows x 61 cols of 0.5 m" in capsys.readouterr().out


def test_bad_input_is_one_line_no_traceback(tmp_path, capsys):
    assert main(["inspect", "indor"]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'indoor'" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert main(["inspect", "--map", str(tmp_path / "none.yaml")]) == 2
    assert f"--map: file not found: {tmp_path / 'none.yaml'}" in capsys.readouterr().err
    assert main(["inspect", "indoor", "--radius", "0"]) == 2
    assert "radius_m" in capsys.readouterr().err
    assert main(["inspect", "indoor", "--set", "motion.start=[100, 100, 0]"]) == 2
    assert "motion.start = (100.0, 100.0) is off the map" in capsys.readouterr().err


def test_scenarios_lists_and_module_entry_point():
    out = subprocess.run([sys.executable, "-m", "gasbench", "scenarios"], capture_output=True, text=True, check=True)
    assert "indoor" in out.stdout and "outdoor" in out.stdout and "random-N" in out.stdout


def test_set_overrides_any_scenario_key(tmp_path, capsys):
    import json

    out = tmp_path / "p"
    assert main(["plan", "random-8", "--set", "sensing.min_range_m=1.0", "--set", "sensing.fov_deg=90",
                 "--out", str(out)]) == 0
    plan = json.loads((out / "plan.json").read_text())
    assert plan["sensing"]["min_range_m"] == 1.0 and plan["sensing"]["fov_rad"] == np.pi / 2
    assert main(["plan", "random-8", "--out", str(tmp_path / "q")]) == 0
    assert json.loads((tmp_path / "q" / "plan.json").read_text())["sensing"]["min_range_m"] == 0.0
    capsys.readouterr()
    for bad, says in ((["--set", "sensing.min_range_m=20"], "below radius_m"),
                      (["--set", "sensing.raduis_m=5"], "did you mean 'radius_m'"),
                      (["--set", "oops"], "expected KEY=VALUE"),
                      (["--set", "gas.sigma_v_m_s=[1"], "not valid YAML"),
                      # a repeated key in a mapping is refused, as in a file (plain YAML keeps the last)
                      (["--set", "sensing={radius_m: 5, radius_m: 3}"], "duplicate key 'radius_m'")):
        assert main(["plan", "random-8", *bad, "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err
        assert says in err and len(err.strip().splitlines()) == 1, err


def test_bench_sizes_only_where_they_apply(tmp_path, capsys):
    csv = tmp_path / "vis.csv"
    assert main(["bench", "visibility", "--sizes", "6", "--csv", str(csv)]) == 0
    import pandas as pd

    assert csv.exists() and len(pd.read_csv(csv)) >= 1
    capsys.readouterr()
    for name in ("sim", "tours", "sweep"):
        assert main(["bench", name, "--sizes", "6", "--csv", str(tmp_path / f"{name}.csv")]) == 2
        assert "--sizes is for the benchmarks visibility, planning" in capsys.readouterr().err
        assert not (tmp_path / f"{name}.csv").exists()


def test_output_paths_that_are_files_are_named_before_any_work(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("")
    assert main(["plan", "random-6", "--out", str(afile)]) == 2
    assert "afile is a file" in capsys.readouterr().err
    assert main(["inspect", "random-6", "--save-grid", str(afile)]) == 2
    captured = capsys.readouterr()
    assert "--save-grid" in captured.err and "candidates" not in captured.out  # refused before the build
    assert main(["inspect", "random-6", "--save-visibility", str(afile / "V")]) == 2
    captured = capsys.readouterr()
    assert "--save-visibility" in captured.err and "candidates" not in captured.out
    assert main(["bench", "visibility", "--sizes", "3", "--csv", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert "it is a folder" in captured.err and "nnz" not in captured.out  # refused before the benchmark
    # a non-empty --out is refused before planning, not after
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("")
    assert main(["plan", "random-6", "--out", str(full)]) == 2
    captured = capsys.readouterr()
    assert "exists and is not empty" in captured.err and "selected" not in captured.out


def test_save_visibility_reports_the_file_it_wrote(tmp_path, capsys):
    target = tmp_path / "new" / "deeper" / "V"
    assert main(["inspect", "random-6", "--save-visibility", str(target)]) == 0
    assert f"V saved       {target}.npz" in capsys.readouterr().out
    assert np.load(f"{target}.npz")["V_shape"][0] > 0


def test_time_limit_must_be_finite_and_positive(capsys):
    for bad in ("nan", "-1", "0", "inf"):
        assert main(["plan", "random-6", "--planner", "exact", "--time-limit", bad]) == 2
        assert "--time-limit must be a finite number of seconds > 0" in capsys.readouterr().err


def test_plan_with_free_sensing_prints_the_bound_in_seconds(capsys):
    assert main(["plan", "random-6", "--set", "sensing.sensing_time_s=0"]) == 0
    assert "lower bound     0.0 s of sensing (sensing time 0; the first LP)" in capsys.readouterr().out


def test_a_radius_beyond_the_map_sees_what_the_diagonal_sees():
    import math

    from gasbench.candidates import SensorGeometry, build_candidates
    from gasbench.grid import random_map

    grid = random_map(7, 0.1, seed=2)
    diag = build_candidates(grid, SensorGeometry(4, math.hypot(6, 6) + 0.01, math.pi))
    huge = build_candidates(grid, SensorGeometry(4, 1e6, math.pi))  # was a 58 TiB allocation
    assert huge.geometry.radius_cells == 1e6
    assert (huge.V != diag.V).nnz == 0 and huge.V.nnz == diag.V.nnz


def test_interrupted_run_and_compare_keep_what_finished(tmp_path, monkeypatch, capsys):
    import pandas as pd

    import gasbench.evaluate as ev

    real = ev._worker_trial
    calls = {"n": 0}

    def stop_on_third(seed, planner):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(seed, planner)

    monkeypatch.setattr(ev, "_worker_trial", stop_on_third)
    out = tmp_path / "run"
    assert main(["run", "random-8", "--set", "sensing.radius_m=4", "--trials", "5", "--out", str(out)]) == 130
    trials = pd.read_csv(out / "trials.csv")
    assert trials[["seed", "trial"]].values.tolist() == [[0, 1], [1, 2]]
    assert set(pd.read_csv(out / "configurations.csv")["seed"]) == {0, 1}
    sources = pd.read_csv(out / "sources.csv")
    assert set(sources["trial"]) == {1, 2} and len(sources) == trials["sources"].sum()
    assert "kept in" in capsys.readouterr().err

    calls["n"] = 0
    cmp_out = tmp_path / "cmp"
    assert main(["compare", "random-8", "--set", "sensing.radius_m=4", "--planners", "greedy", "conv-spp",
                 "--trials", "2", "--out", str(cmp_out)]) == 130
    table = pd.read_csv(cmp_out / "comparison.csv")
    assert table["planner"].tolist() == ["greedy"] and len(pd.read_csv(cmp_out / "trials.csv")) == 2


def test_every_way_in_checks_the_time_limit(capsys):
    # the check lives in plan_scenario and compare, so library callers get it too
    import pytest

    from gasbench.compare import compare
    from gasbench.errors import GasbenchError
    from gasbench.pipeline import plan_scenario
    from gasbench.scenario import load_scenario

    sc = load_scenario("random-6")
    for call in (lambda: plan_scenario(sc, planner="exact", time_limit=float("nan")),
                 lambda: compare(sc, ["exact"], trials=1, time_limit=-1.0)):
        with pytest.raises(GasbenchError, match="time_limit must be a finite number of seconds > 0"):
            call()
    assert main(["compare", "random-6", "--planners", "exact", "--trials", "1", "--time-limit", "nan"]) == 2
    assert "--time-limit must be a finite number of seconds > 0, got nan" in capsys.readouterr().err


@pytest.mark.parametrize("message, shown", [("Unable to allocate 74.5 GiB", "Unable to allocate 74.5 GiB"),
                                            ("", "no details")])
def test_running_out_of_memory_is_one_line_naming_what_to_shrink(monkeypatch, capsys, message, shown):
    import gasbench.candidates as candidates

    def huge(*args, **kwargs):
        raise MemoryError(message)

    monkeypatch.setattr(candidates, "build_candidates", huge)
    assert main(["inspect", "random-6"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"out of memory ({shown})" in err and "smaller map" in err


@pytest.mark.parametrize("argv, stream", [(["scenarios"], "stdout"), (["--help"], "stdout"), ([], "stdout"),
                                          (["run", "--help"], "stdout"),
                                          (["sweep", "experiments/sensitivity.yaml", "--dry-run"], "stdout"),
                                          (["run", "no-such-scenario"], "stderr")])
def test_a_reader_that_goes_away_ends_the_command_quietly(argv, stream, tmp_path):
    # `gasbench ... | head`: the reader of stdout (or stderr) is gone before the command writes
    import os
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        extra = ["--out", str(tmp_path / "dry")] if argv[:1] == ["sweep"] else []
        env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # buffered, as in a shell
        pipes = {"stdout": write_end, "stderr": subprocess.PIPE} if stream == "stdout" else \
            {"stdout": subprocess.PIPE, "stderr": write_end}
        p = subprocess.run([sys.executable, "-m", "gasbench", *argv, *extra], cwd=repo, env=env, timeout=120,
                           **pipes)
    finally:
        os.close(write_end)
    other = p.stderr if stream == "stdout" else p.stdout
    assert p.returncode == 141 and other == b""


def test_a_closed_stdout_is_no_error():
    # `gasbench scenarios >&-`: Python sets sys.stdout to None; nothing to print to, no crash
    p = subprocess.run(["sh", "-c", f"'{sys.executable}' -m gasbench scenarios >&-"], capture_output=True)
    assert p.returncode == 0 and p.stderr == b""


def test_a_broken_pipe_elsewhere_is_not_taken_for_a_gone_reader(monkeypatch):
    # e.g. a socket: stdout and stderr are fine, so the error goes on up
    import gasbench.cli as cli

    def broken(args):
        raise BrokenPipeError("socket to the scheduler")

    monkeypatch.setitem(cli._COMMANDS, "scenarios", broken)
    with pytest.raises(BrokenPipeError, match="socket"):
        main(["scenarios"])


def test_a_scenario_with_pipes_plans_and_runs_on_another_map(tmp_path, capsys):
    # indoor draws leaks on its pipes only; on a --map map they are along every wall instead
    assert main(["inspect", "random-12", "--save-grid", str(tmp_path / "g")]) == 0
    site = str(tmp_path / "g" / "grid.yaml")
    assert main(["plan", "indoor", "--map", site, "--cell", "1.0"]) == 0
    out = capsys.readouterr().out
    assert "free cells      130" in out and "scenario        indoor@grid " in out
    assert main(["run", "indoor", "--map", site, "--cell", "1.0", "--trials", "1", "--out", str(tmp_path / "r")]) == 0
    captured = capsys.readouterr()
    assert "grid.yaml has no pipe runs, so leaks are drawn along all its walls" in captured.err
    assert "Gas Sources" in captured.out


def test_a_visibility_matrix_too_big_for_the_memory_is_refused_or_warned(monkeypatch, capsys):
    import gasbench.pipeline
    from gasbench.candidates import SensorGeometry, build_candidates, build_memory
    from gasbench.scenario import load_scenario

    sc = load_scenario("random-26")
    grid = sc.load_grid()
    least, most = build_memory(grid, sc.geometry(grid.cell_size))
    cands = build_candidates(grid, SensorGeometry(4, 15, math.pi))
    assert least < 5 * 2**20 < most  # bench visibility: 4.6 MiB measured, nnz 169,618
    assert cands.nnz * 21 < most
    monkeypatch.setattr(gasbench.pipeline, "available_memory", lambda: least / 2)
    assert main(["inspect", "random-26"]) == 2
    assert "needs at least" in capsys.readouterr().err
    monkeypatch.setattr(gasbench.pipeline, "available_memory", lambda: (least + most) / 2)
    with pytest.warns(UserWarning, match=r"random\.yaml: the visibility matrix .* may need up to .* GiB"):
        assert main(["plan", "random-26", "--planner", "greedy"]) == 0
    monkeypatch.setattr(gasbench.pipeline, "available_memory", lambda: 2 * most)
    import warnings

    with warnings.catch_warnings(record=True) as seen:
        assert main(["inspect", "random-26"]) == 0
    assert not [w for w in seen if "may need" in str(w.message)]


def test_map_flag_names_and_pipes(tmp_path, capsys, monkeypatch):
    from gasbench.cli import _scenario_from_args, build_parser

    assert main(["inspect", "random-12", "--save-grid", str(tmp_path / "g")]) == 0
    site = tmp_path / "g" / "grid.yaml"
    (tmp_path / "p.yaml").write_text("pipes:\n  - [[0.5, 0.5], [5.5, 0.5]]\n")
    sc = tmp_path / "plant.yaml"
    sc.write_text(f"base: indoor\nname: plant\nmap: {{ros: {site}, pipes: p.yaml, cell_size_m: 1.0}}\n"
                  "motion: {start: null}\n")

    def scenario(*argv):
        args = build_parser().parse_args(["inspect", *argv])
        args.argv = list(argv)
        return _scenario_from_args(args)

    # the scenario's own map: its name (which seeds the trials) and its pipes stay, however
    # either path is spelt
    own = scenario(str(sc), "--map", str(site))
    assert own.name == "plant" and own.map.pipes == str(tmp_path / "p.yaml") and own.gas.sources.pipes_only
    (tmp_path / "alias").symlink_to(tmp_path / "g")
    spelt = tmp_path / "plant2.yaml"
    spelt.write_text(sc.read_text().replace(str(site), str(tmp_path / "alias" / ".." / "g" / "grid.yaml")))
    assert scenario(str(spelt), "--map", str(tmp_path / "alias" / "grid.yaml")).map.pipes == str(tmp_path / "p.yaml")
    # a relative --set path is where the user stands, not beside the scenario file
    monkeypatch.chdir(tmp_path)
    rel = scenario("indoor", "--map", str(site), "--set", "map.pipes=p.yaml")
    assert rel.map.pipes == str(tmp_path / "p.yaml") and rel.gas.sources.pipes_only
    # another map with pipes given on the command line keeps pipes_only
    (tmp_path / "other.yaml").write_text(site.read_text())
    mine = scenario(str(sc), "--map", str(tmp_path / "other.yaml"), "--set", f"map.pipes={tmp_path / 'p.yaml'}")
    assert mine.name == "plant@other" and mine.map.pipes == str(tmp_path / "p.yaml") and mine.gas.sources.pipes_only
    plain = scenario(str(sc), "--map", str(tmp_path / "other.yaml"))
    assert plain.map.pipes is None and not plain.gas.sources.pipes_only
    # a map file whose name is no scenario name says how to name the results
    (tmp_path / "site:2026.yaml").write_text(site.read_text())
    assert main(["inspect", "--map", str(tmp_path / "site:2026.yaml")]) == 2
    assert "the results would be named 'site:2026', after the map's file" in capsys.readouterr().err
    assert scenario("--map", str(tmp_path / "site:2026.yaml"), "--set", "name=site").name == "site"
