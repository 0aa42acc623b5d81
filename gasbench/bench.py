"""Benchmarks that print a table and write CSV (``gasbench bench NAME``).

Speed and memory are measured here, never asserted in tests.  Each benchmark returns
a :class:`pandas.DataFrame`; the CLI prints it and writes ``--csv``.
"""

from __future__ import annotations

import gc
import math
import time
import tracemalloc
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pandas loads when a table is made: the CLI's parser reads BENCHMARKS
    import pandas as pd

__all__ = ["BENCHMARKS", "bench_visibility"]


def _frame(rows: list[dict[str, object]]) -> pd.DataFrame:
    import pandas as pd

    return pd.DataFrame(rows)


def _timed(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    best, out = math.inf, None
    for _ in range(repeat):
        gc.collect()
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _peak_mib(fn: Callable[[], object]) -> float:
    gc.collect()
    tracemalloc.start()
    try:
        fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


def bench_visibility(
    sizes: Sequence[int] = (26, 70, 140, 200),
    radii: Sequence[float] = (15, 30),
    fovs_deg: Sequence[float] = (180, 90),
    headings: int = 4,
    seed: int = 0,
    repeat: int = 2,
) -> pd.DataFrame:
    """Visibility-matrix build on the paper's random maps (10% obstacles).

    Columns: n, radius_cells, fov_deg, candidates, nnz, seconds (best of
    ``repeat``, crossing tables warm), peak_mib (numpy allocations, via tracemalloc), and
    least_mib / most_mib, the estimate the memory guard checks before a build
    (:func:`gasbench.candidates.build_memory`).
    """
    from gasbench.candidates import SensorGeometry, build_candidates, build_memory, crossings
    from gasbench.grid import random_map

    rows = []
    for n in sizes:
        grid = random_map(n, 0.1, seed=seed)
        for r in radii:
            crossings(float(r))  # one-off per radius, cached: not part of a build
            for fov in fovs_deg:
                geom = SensorGeometry(headings, float(r), math.radians(fov))
                seconds, cands = _timed(lambda g=geom, m=grid: build_candidates(m, g), repeat)
                peak = _peak_mib(lambda g=geom, m=grid: build_candidates(m, g))
                least, most = build_memory(grid, geom)
                rows.append({"n": n, "radius_cells": r, "fov_deg": fov, "candidates": cands.n, "nnz": cands.nnz,
                             "seconds": round(seconds, 4), "peak_mib": round(peak, 1),
                             "least_mib": round(least / 2**20, 1), "most_mib": round(most / 2**20, 1)})
                del cands
    return _frame(rows)


def bench_sim(scenario: str = "indoor", trials: int = 5) -> pd.DataFrame:
    """One simulated trial end to end, by stage: world build, motion, sweeps (ray casts
    at the scenario's pan step), beam integration, sensor; beams per second.

    The plan is made once (conv-SPP) and not timed here (see ``bench planning``).
    """
    from gasbench.evaluate import draw_trial, field_of, sensor_of, sweep_options, trial_rng, world_of
    from gasbench.pipeline import plan_scenario
    from gasbench.scenario import load_scenario
    from gasbench.sim.execute import execute

    sc = load_scenario(scenario)
    res = plan_scenario(sc)
    grid = res.problem.grid
    rows = []
    for seed in range(trials):
        t0 = time.perf_counter()
        with world_of(sc, grid) as world:
            t_world = time.perf_counter() - t0
            rng = trial_rng(sc, seed)
            t1 = time.perf_counter()
            setup = draw_trial(sc, grid, seed, rng)
            field = field_of(sc, grid, setup)
            t_setup = time.perf_counter() - t1
            ex = execute(res.plan, world, field, sensor_of(sc), rng, **sweep_options(sc))
        total = time.perf_counter() - t0
        n = int(ex.beams["step"].size)
        rows.append({"scenario": scenario, "seed": seed, "world_s": round(t_world, 4),
                     "sources_plume_s": round(t_setup, 4),
                     **{f"{k}_s": round(v, 4) for k, v in ex.timings.items()},
                     "trial_total_s": round(total, 4), "beams": n,
                     "beams_per_s": round(n / max(ex.timings["sweeps"] + ex.timings["integration"], 1e-9)),
                     "us_per_beam": round(1e6 * ex.timings["sweeps"] / max(n, 1), 2)})  # sweeps' time per beam
    return _frame(rows)


def bench_planning(
    sizes: Sequence[int] = (3, 5, 10, 15, 20, 26, 40, 55, 70),
    radii: Sequence[float] = (15, 30),
    fovs_deg: Sequence[float] = (180, 90),
    seeds: Sequence[int] = (0, 1),
    exact_up_to: int = 26,
    exact_time_limit: float = 120.0,
) -> pd.DataFrame:
    """Paper Fig. 7 as a table: per random map the LP lower bound, conv-SPP, greedy and
    exact (maps up to ``exact_up_to`` cells a side, ``exact_time_limit`` [s]) with the
    seconds each took; ``exact_status`` says whether the optimum was proven.  The map's
    row also names its size ``n``, ``seed``, ``radius_cells`` and ``fov_deg``; counts are
    in configurations (unit costs)."""
    import numpy as np

    from gasbench.candidates import SensorGeometry, build_candidates
    from gasbench.grid import random_map
    from gasbench.planners.cover import conv_spp, exact_cover, greedy_cover

    rows = []
    for n in sizes:
        for seed in seeds:
            grid = random_map(n, 0.1, seed=seed)
            for r in radii:
                for fov in fovs_deg:
                    cands = build_candidates(grid, SensorGeometry(4, float(r), math.radians(fov)))
                    cost = np.ones(cands.n)
                    t0 = time.perf_counter()
                    cs = conv_spp(cands.V, cost)
                    t1 = time.perf_counter()
                    gr = greedy_cover(cands.V, cost)
                    t2 = time.perf_counter()
                    row = {"n": n, "seed": seed, "radius_cells": r, "fov_deg": fov, "candidates": cands.n,
                           "lower_bound": round(cs.lower_bound, 3), "conv_spp": cs.n_selected,
                           "conv_spp_s": round(t1 - t0, 3), "greedy": gr.n_selected, "greedy_s": round(t2 - t1, 3)}
                    if n <= exact_up_to:
                        ex = exact_cover(cands.V, cost, time_limit=exact_time_limit, warm_start=cs.selected)
                        row.update({"exact": ex.n_selected, "exact_bound": round(ex.lower_bound, 3),
                                    "exact_status": str(ex.status), "exact_s": round(time.perf_counter() - t2, 3)})
                    rows.append(row)
    return _frame(rows)


def bench_tours(scenarios: Sequence[str] = ("indoor", "outdoor"), time_limit: float = 120.0) -> pd.DataFrame:
    """End-to-end ``plan`` times per stage and the tour gap of repetitive nearest
    neighbour and the improved tour against the exact tour, on the scenarios' plans."""
    from gasbench.pipeline import load_problem, plan_scenario
    from gasbench.planners.tour import plan_tour
    from gasbench.scenario import load_scenario

    rows = []
    for name in scenarios:
        sc = load_scenario(name)
        t0 = time.perf_counter()
        problem = load_problem(sc)
        res = plan_scenario(sc, problem=problem)
        total = time.perf_counter() - t0
        nodes = np.concatenate([[problem.start], res.cover.selected]).astype(np.int64)
        dist, _ = problem.graph.shortest(nodes)
        D = dist[:, nodes]
        tours = {m: plan_tour(D, m, time_limit=time_limit) for m in ("rnn", "improved", "exact")}
        best = tours["exact"].cost
        rows.append({
            "scenario": name, "configurations": res.cover.n_selected, "plan_total_s": round(total, 3),
            **{f"{k}_s": round(v, 3) for k, v in res.plan.timings.items()},
            "rnn_travel_s": tours["rnn"].cost, "improved_travel_s": tours["improved"].cost,
            "exact_travel_s": best, "exact_optimal": tours["exact"].optimal,
            "exact_tour_s": round(tours["exact"].seconds, 2),
            "rnn_gap_pct": round(100 * (tours["rnn"].cost - best) / best, 2),
            "improved_gap_pct": round(100 * (tours["improved"].cost - best) / best, 2),
        })
    return _frame(rows)


def bench_sweep(planners: Sequence[str] = ("greedy", "conv-spp"), maps: Sequence[int] = (40, 12),
                size: int = 26) -> pd.DataFrame:
    """Sweep executors on a plan sweep of random ``size`` x ``size`` maps: tasks/s with 1 and 2 local
    worker processes, and with a 2-worker local Dask cluster (if ``distributed`` is
    installed).  ``overhead_ms`` = (wall x workers - Σ task time) / tasks; pool start-up
    is excluded from ``wall_s`` (the pools are warmed first) and reported apart."""
    import shutil
    import tempfile
    from pathlib import Path

    from gasbench.sweep import expand, local_executor, run_sweep, run_task, spec_from_dict

    n = int(size)

    def spec(planner: str, count: int):
        return spec_from_dict({"name": "bench", "kind": "plan", "scenarios": ["random"],
                               "overrides": {"map.random.n": n, "sensing.radius_m": 15.0, "sensing.fov_deg": 180.0},
                               "grid": {"map.random.seed": {"start": 0, "stop": count - 1}}, "planners": [planner]})

    def measure(label: str, make, workers: int, tasks, started: float = 0.0) -> dict[str, object]:
        """``started`` [s]: start-up spent before ``make`` (a Dask cluster's)."""
        t0 = time.perf_counter() - started
        ex = make()
        warm = expand(spec_from_dict({"name": "warm", "kind": "plan", "scenarios": ["random-3"],
                                      "planners": ["greedy"], "grid": {"map.random.seed": list(range(4 * workers))}}))
        list(ex.map(run_task, warm))
        startup = time.perf_counter() - t0
        out = Path(tempfile.mkdtemp(prefix="gasbench-bench-"))
        try:
            s = run_sweep(tasks, out, ex, max_inflight=2 * workers)
        finally:
            shutil.rmtree(out, ignore_errors=True)
            if label == "local":
                ex.shutdown()
        return {"executor": label, "workers": workers, "tasks": s.done, "wall_s": round(s.wall_s, 3),
                "tasks_per_s": round(s.done / s.wall_s, 3), "mean_task_s": round(s.busy_s / s.done, 4),
                "overhead_ms": round(1000 * (s.wall_s * workers - s.busy_s) / s.done, 2),
                "startup_s": round(startup, 2)}

    rows = []
    for planner, count in zip(planners, maps, strict=True):
        tasks = expand(spec(planner, count))
        for w in (1, 2):
            rows.append({"planner": planner, "map": f"{n}x{n}", **measure("local", lambda w=w: local_executor(w), w,
                                                                        tasks)})
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            continue
        t0 = time.perf_counter()
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, silence_logs=40) as cluster, Client(cluster) as client:
            rows.append({"planner": planner, "map": f"{n}x{n}",
                         **measure("dask", lambda c=client: c.get_executor(pure=False), 2, tasks,
                                   started=time.perf_counter() - t0)})
    return _frame(rows)


BENCHMARKS: dict[str, Callable[..., pd.DataFrame]] = {
    "sweep": bench_sweep,
    "visibility": bench_visibility, "sim": bench_sim, "planning": bench_planning, "tours": bench_tours,
}
#: The benchmarks that run on random maps of given sizes (``--sizes``).
SIZED = ("visibility", "planning")
