"""Scenario → plan: grid, candidates, cover, pose graph, tour, plan, with stage timings.

This is the one place that strings the pure stages together; the CLI, the evaluator,
the sweeps and the Gymnasium env all call :func:`plan_scenario` (or reuse its parts).
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gasbench.candidates import Candidates, build_candidates, check_coverable
from gasbench.errors import GasbenchError, check_time_limit
from gasbench.grid import OccupancyGrid
from gasbench.motion import PoseGraph, build_pose_graph, heading_index
from gasbench.plan import Plan, build_plan
from gasbench.planners.cover import Cover
from gasbench.planners.tour import Tour, plan_tour
from gasbench.scenario import Scenario

__all__ = ["PlanningResult", "Problem", "check_time_limit", "load_problem", "plan_from_order", "plan_scenario",
           "start_node"]


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """Everything a planner needs: grid, candidates (with V), pose graph, start pose.

    Attributes:
        scenario: the scenario it was built from.
        grid: the occupancy grid (cell size [m], origin [m]).
        cands: the candidates; candidate ``c`` is column ``c`` of ``cands.V`` (free cells
            x candidates), free cell ``c // |Θ|`` at heading ``c % |Θ|``.
        graph: the pose graph; its node ``c`` is candidate ``c``'s pose, and
            ``graph.shortest(nodes)`` gives travel times [s] from those nodes.
        start: the pose-graph node the robot starts from and returns to.
        cost: sensing time of each candidate [s], shape ``(cands.n,)``.
        timings: build time of each stage [s] (grid, candidates, pose_graph).
    """

    scenario: Scenario
    grid: OccupancyGrid
    cands: Candidates
    graph: PoseGraph
    start: int
    cost: np.ndarray
    timings: dict[str, float]


@dataclasses.dataclass(frozen=True, eq=False)
class PlanningResult:
    """What :func:`plan_scenario` returns: the problem it planned, the planner's cover,
    the tour over it and the executable plan (``plan.mission_time_s`` [s])."""

    problem: Problem
    cover: Cover
    tour: Tour
    plan: Plan


def start_node(scenario: Scenario, grid: OccupancyGrid, graph: PoseGraph) -> int:
    """Pose-graph node of the scenario's start pose (default: first free cell, east)."""
    cell = scenario.start_cell(grid)
    if cell is None:
        return 0
    index = {tuple(rc): i for i, rc in enumerate(graph.cells.tolist())}
    h = heading_index(np.radians(scenario.motion.start[2]), graph.n_headings)
    return graph.node(index[cell], h)


def available_memory() -> float | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``), or None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def check_build_memory(scenario: Scenario, grid: OccupancyGrid) -> None:
    """Refuse a visibility matrix whose build cannot fit in the memory available, and
    warn where it may not (see :func:`gasbench.candidates.build_memory`): a cell size far
    below the sensing radius would otherwise end in the kernel's out-of-memory kill."""
    import warnings

    from gasbench.candidates import build_memory

    avail = available_memory()
    if avail is None:
        return
    least, most = build_memory(grid, scenario.geometry(grid.cell_size))
    gib = 2.0**30
    what = (f"{scenario.map.ros or scenario.path or scenario.name}: the visibility matrix at map.cell_size_m = "
            f"{grid.cell_size:g} m (sensing.radius_m = {scenario.sensing.radius_m:g} m, "
            f"{grid.shape[0]} x {grid.shape[1]} cells)")
    fix = "use coarser cells (map.cell_size_m, --cell) or a shorter radius"
    if least > avail:
        raise GasbenchError(f"{what} needs at least {least / gib:.1f} GiB to build, more than the "
                            f"{avail / gib:.1f} GiB available; {fix}")
    if most > avail:
        warnings.warn(f"{what} may need up to {most / gib:.1f} GiB to build (if most cells in range are "
                      f"visible), more than the {avail / gib:.1f} GiB available; if it runs out, {fix}",
                      stacklevel=2)


def load_problem(scenario: Scenario, grid: OccupancyGrid | None = None) -> Problem:
    """Build the grid, candidates, pose graph and start node of a scenario."""
    timings = {}
    t0 = time.perf_counter()
    if grid is None:
        grid = scenario.load_grid()
    timings["grid"] = time.perf_counter() - t0
    check_build_memory(scenario, grid)
    cands = build_candidates(grid, scenario.geometry(grid.cell_size))
    check_coverable(cands)  # names any free cell no candidate sees
    timings["candidates"] = cands.build_seconds
    t1 = time.perf_counter()
    graph = build_pose_graph(grid, scenario.sensing.headings, scenario.motion.move_time_s,
                             scenario.motion.rotate_time_s)
    start = start_node(scenario, grid, graph)
    unreachable = graph.unreachable_cells(start)
    if unreachable.size:
        where = ", ".join(f"(row {r}, col {c})" for r, c in graph.cells[unreachable[:5]].tolist())
        raise GasbenchError(
            f"{scenario.name}: {unreachable.size} free cell(s) cannot be reached from the start pose "
            f"{graph.pose(start)} on the pose graph (|Θ| = {graph.n_headings}), e.g. {where}"
        )
    timings["pose_graph"] = time.perf_counter() - t1
    cost = np.full(cands.n, scenario.sensing.sensing_time)
    return Problem(scenario, grid, cands, graph, start, cost, timings)


def _own_order(cover: Cover, tour_nodes: np.ndarray) -> list[int] | None:
    """The planner's own visiting order (an online planner's ``Cover.info["order"]``) as
    tour-node positions, start first, each once; None when the planner has none or it
    does not visit exactly the selection."""
    own = cover.info.get("order")
    if not own:
        return None
    position = {int(c): i for i, c in enumerate(tour_nodes[1:], start=1)}
    if set(map(int, own)) != set(position):
        return None
    return [0, *dict.fromkeys(position[int(c)] for c in own)]


def plan_scenario(
    scenario: Scenario,
    planner: str = "conv-spp",
    tour: str = "improved",
    time_limit: float | None = None,
    problem: Problem | None = None,
    cover_options: dict[str, Any] | None = None,
    grid_file: str | None = None,
) -> PlanningResult:
    """Plan an inspection: cover, tour and the executable plan.

    Args:
        scenario: the scenario to plan (see :func:`gasbench.scenario.load_scenario`).
        planner: a planner of :mod:`gasbench.planners.zoo` (``conv-spp``, ``exact``,
            ``greedy``, ``next-best-smell``, ``lawnmower``, ``random``, or one added
            with :func:`~gasbench.planners.zoo.register_planner`).
        tour: tour method (``rnn``, ``improved``, ``exact``).
        time_limit: time limit [s] of the exact cover / exact tour solvers.
        problem: a prebuilt :func:`load_problem` of ``scenario`` (skips building the
            grid, candidates and pose graph).
        cover_options: keyword options of the planner (e.g. ``{"seed": 3}`` for
            ``random``, the :class:`~gasbench.planners.cover.ConvSPPOptions` fields for
            ``conv-spp``; see :func:`gasbench.planners.zoo.planner_options`), checked
            before any work (:func:`gasbench.planners.zoo.check_options`) and recorded
            in ``plan.planner_options`` (with ``exact``'s ``time_limit`` from
            ``time_limit`` unless they set it).
        grid_file: the grid file the plan names (``Plan.grid["file"]``).

    Returns:
        The problem, the cover, the tour and the plan (:class:`PlanningResult`).
    """
    from gasbench.planners import zoo

    check_time_limit(time_limit)
    opts = dict(cover_options or {})
    if time_limit is not None and planner == "exact":
        opts.setdefault("time_limit", time_limit)
    zoo.check_options(planner, opts)  # before the grid, candidates and pose graph are built
    problem = problem or load_problem(scenario)
    timings = dict(problem.timings)
    t0 = time.perf_counter()
    cover = zoo.select(problem, planner, **opts)
    timings["cover"] = time.perf_counter() - t0

    def tour_of(D: np.ndarray, own: list[int] | None) -> Tour:
        return plan_tour(D, tour, time_limit=time_limit if time_limit is not None else 60.0, order=own)

    return _tour_and_plan(scenario, problem, cover, tour_of, timings, grid_file, opts)


def plan_from_order(scenario: Scenario, order: Any, problem: Problem | None = None,
                    planner: str = "given", grid_file: str | None = None) -> PlanningResult:
    """The plan that visits the configurations ``order`` in that order, from the start
    pose and back to it: e.g. a Gymnasium episode's ``env.visited``, to save, execute or
    score it as ``gasbench run`` would.

    Args:
        order: candidate indices, each once, that together see every free cell (checked
            as a planner's cover is, see :func:`gasbench.planners.zoo.check_cover`).
        problem: a prebuilt :func:`load_problem` of ``scenario`` (e.g. ``env.problem``).
        planner: the name the plan and its trials carry.

    Returns:
        The plan (its tour method ``given``, travel time [s] that of the order as given)
        with the cover and problem it was made from.
    """
    from gasbench.planners import zoo
    from gasbench.planners.cover import CoverStatus
    from gasbench.planners.tour import tour_cost

    problem = problem or load_problem(scenario)
    timings = dict(problem.timings)
    sel = np.asarray(order)
    # 1-d distinct integer candidates that see every free cell, as a planner's cover must be
    cover = zoo.check_cover(planner, Cover(sel, 0.0, 0.0, CoverStatus.FEASIBLE, planner), problem)
    cover = dataclasses.replace(cover, objective=float(problem.cost[cover.selected].sum()),
                                info={"order": [int(c) for c in sel]})

    def tour_of(D: np.ndarray, own: list[int] | None) -> Tour:
        if own is None:  # cannot happen: the cover is the order's candidates, each once
            raise GasbenchError("order: its candidates are not the cover's")
        if not np.isfinite(D).all():
            a, b = np.argwhere(~np.isfinite(D))[0]
            raise GasbenchError(f"order: the robot cannot travel from tour node {a} to tour node {b}")
        return Tour(tuple(own), tour_cost(D, own), "given")

    return _tour_and_plan(scenario, problem, cover, tour_of, timings, grid_file)


def _tour_and_plan(scenario: Scenario, problem: Problem, cover: Cover,
                   tour_of: Callable[[np.ndarray, list[int] | None], Tour], timings: dict[str, float],
                   grid_file: str | None, planner_options: dict[str, Any] | None = None) -> PlanningResult:
    """The tour over ``cover`` (``tour_of(D, own_order)``, D the travel times [s] between
    the start and the selection) and the plan along it (recording the planner's options)."""
    t1 = time.perf_counter()
    tour_nodes = np.concatenate([[problem.start], cover.selected]).astype(np.int64)
    dist, pred = problem.graph.shortest(tour_nodes)
    D = dist[:, tour_nodes]
    timings["distances"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    tr = tour_of(D, _own_order(cover, tour_nodes))
    timings["tour"] = time.perf_counter() - t2
    plan = build_plan(
        scenario=scenario.name, grid=problem.grid, cands=problem.cands, graph=problem.graph, cover=cover,
        tour=tr, start_node=problem.start, dist_pred=(dist, pred), tour_nodes=tour_nodes,
        sensing_time=scenario.sensing.sensing_time, radius_m=scenario.sensing.radius_m,
        grid_file=grid_file, timings=timings, planner_options=planner_options,
    )
    return PlanningResult(problem, cover, tr, plan)
