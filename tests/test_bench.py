"""The benchmark tables: each runs small, and its columns say what was measured."""

from __future__ import annotations

import math
import time

import numpy as np

from gasbench.bench import bench_planning, bench_sim, bench_tours, bench_visibility
from gasbench.candidates import SensorGeometry, build_candidates
from gasbench.grid import random_map
from gasbench.planners.cover import exact_cover


def test_bench_visibility_counts_the_matrix_it_builds():
    df = bench_visibility(sizes=(26,), radii=(15,), fovs_deg=(180,), repeat=1)
    (row,) = df.to_dict("records")
    cands = build_candidates(random_map(26, 0.1, seed=0), SensorGeometry(4, 15.0, math.pi))
    assert (row["candidates"], row["nnz"]) == (cands.n, cands.nnz)
    assert 0 < row["least_mib"] < row["peak_mib"] < row["most_mib"] and row["seconds"] > 0  # 0.5 < 4.6 < 16
    # a column's unit is in its name, as in every other CSV (README Conventions): a bare
    # fov of 180 would read as radians
    assert (row["radius_cells"], row["fov_deg"]) == (15, 180) and not {"radius", "fov"} & set(row)


def test_bench_planning_rows_hold_the_planners_results_and_times():
    t0 = time.perf_counter()
    df = bench_planning(sizes=(6,), radii=(4,), fovs_deg=(180,), seeds=(0, 1), exact_up_to=6, exact_time_limit=20)
    wall = time.perf_counter() - t0
    assert len(df) == 2 and set(df["exact_status"]) == {"optimal"}
    assert (df["radius_cells"] == 4).all() and (df["fov_deg"] == 180).all() and not {"radius", "fov"} & set(df)
    assert (np.ceil(df["lower_bound"] - 1e-6) <= df["exact"]).all()
    assert (df["exact"] <= df["conv_spp"]).all() and (df["conv_spp"] <= df["greedy"] + 2).all()
    assert 0 < (df["conv_spp_s"] + df["greedy_s"] + df["exact_s"]).sum() <= wall
    cands = build_candidates(random_map(6, 0.1, seed=1), SensorGeometry(4, 4.0, math.pi))
    assert df.loc[1, "exact"] == exact_cover(cands.V, np.ones(cands.n)).n_selected


def test_bench_sim_times_one_trial_by_stage():
    df = bench_sim(scenario="random-8", trials=1)
    (row,) = df.to_dict("records")
    stages = row["motion_s"] + row["sweeps_s"] + row["integration_s"] + row["sensor_s"]
    assert 0 < stages <= row["trial_total_s"] and row["beams"] > 0
    assert math.isclose(row["us_per_beam"], 1e6 * row["sweeps_s"] / row["beams"], rel_tol=0.02)


def test_bench_tours_gaps_against_the_exact_tour():
    (row,) = bench_tours(scenarios=("random-12",), time_limit=20).to_dict("records")
    assert row["exact_optimal"]
    assert row["exact_travel_s"] <= row["improved_travel_s"] <= row["rnn_travel_s"]
    for method in ("rnn", "improved"):
        gap = 100 * (row[f"{method}_travel_s"] / row["exact_travel_s"] - 1)
        assert math.isclose(row[f"{method}_gap_pct"], gap, abs_tol=0.06)
    stages = sum(row[f"{k}_s"] for k in ("grid", "candidates", "pose_graph", "cover", "distances", "tour"))
    assert math.isclose(row["plan_total_s"], stages, abs_tol=0.01)
