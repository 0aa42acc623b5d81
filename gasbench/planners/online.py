"""Online and practitioner baselines, run through :class:`~gasbench.envs.inspection.InspectionEnv`.

Each planner drives a geometric (``sim=False``) inspection episode from the start pose
until every free cell is seen and returns the configurations it swept as a
:class:`~gasbench.planners.cover.Cover`, so it plugs into ``gasbench plan|run|sweep
--planner NAME`` like the offline cover planners.  The tour stage re-orders the
configurations there; the planner's own visiting order and the mission time of that
order are kept in ``Cover.info["order"]`` and ``Cover.info["online_mission_time_s"]``.

* ``next-best-smell`` (after Polvara et al., "A next-best-smell approach for remote gas
  detection with a mobile robot", 2018): at every step, score every candidate that still
  adds coverage by a multi-criteria utility of its travel time, its information gain
  (newly seen free cells) and its sensing time, and go to the best one;
* ``lawnmower``: the practitioners' predefined survey: boustrophedon lanes along the
  long side of the map, a stop every ``stop_spacing_m`` on each lane where the robot
  scans every heading, then a clean-up pass over whatever the lanes left unseen;
* ``random``: uniformly random candidates among those that still add coverage — a floor.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from gasbench.errors import GasbenchError
from gasbench.planners.cover import Cover, CoverStatus

if TYPE_CHECKING:
    from gasbench.envs.inspection import InspectionEnv
    from gasbench.pipeline import Problem

__all__ = ["NBS_WEIGHTS", "OPTIONS", "check_options", "lawnmower", "lawnmower_route", "next_best_smell",
           "random_cover", "rollout"]

#: Default criterion weights of next-best-smell: travel time, information gain, sensing time.
NBS_WEIGHTS = {"travel": 0.4, "gain": 0.5, "sensing": 0.1}

#: The options each baseline takes (see its docstring).
OPTIONS: dict[str, tuple[str, ...]] = {
    "next-best-smell": ("weights",),
    "lawnmower": ("lane_spacing_m", "stop_spacing_m"),
    "random": ("seed",),
}


def _check_opts(planner: str, opts: dict[str, Any]) -> None:
    allowed = OPTIONS[planner]
    bad = set(opts) - set(allowed)
    if bad:
        raise GasbenchError(f"{planner}: unknown option(s) {sorted(bad)}; allowed: {sorted(allowed) or 'none'}")


def check_options(planner: str, opts: dict[str, Any]) -> None:
    """Check the options of the baseline ``planner`` (a key of :data:`OPTIONS`) before it
    runs: the names, then the values, with the planner's own errors."""
    _check_opts(planner, opts)
    if planner == "next-best-smell":
        _nbs_weights(opts)
    elif planner == "lawnmower":
        for name in OPTIONS["lawnmower"]:
            _spacing(name, opts.get(name))
    else:
        _seed(opts)


def rollout(problem: Problem, choose: Callable[[InspectionEnv, dict[str, Any]], int | None], planner: str,
            max_steps: int | None = None) -> Cover:
    """Run one geometric episode with ``choose(env, info) -> candidate`` and wrap it as a Cover.

    ``choose`` returns the next candidate (one whose ``info["action_mask"]`` is 1, or
    the episode cannot end) or ``None`` when it has no more to offer; the rollout stops
    when every free cell is covered.

    Raises:
        GasbenchError: the policy stopped, or exceeded ``max_steps`` (default: the number
            of candidates), before every free cell was covered.
    """
    from gasbench.envs.inspection import InspectionEnv

    t0 = time.perf_counter()
    env = InspectionEnv(problem=problem, sim=False)
    try:
        _, info = env.reset(seed=0)
        limit = problem.cands.n if max_steps is None else int(max_steps)
        terminated = problem.cands.n_free == 0
        while not terminated:
            if info["steps"] >= limit:
                raise GasbenchError(f"{planner}: no full coverage after {limit} configurations "
                                    f"({100 * info['coverage']:.1f}% of the free cells seen)")
            action = choose(env, info)
            if action is None:
                raise GasbenchError(f"{planner}: stopped with {100 * info['coverage']:.1f}% of the free cells seen")
            _, _, terminated, _, info = env.step(int(action))
        order = env.visited
        mission = env.mission_time_s
        travel = info["travel_time_s"]
    finally:
        env.close()
    selected = np.array(sorted(set(order)), dtype=np.int64)
    objective = float(problem.cost[selected].sum()) if selected.size else 0.0
    timings = {"total": time.perf_counter() - t0}
    return Cover(selected, objective, 0.0, CoverStatus.FEASIBLE, planner, (), timings,
                 {"order": [int(c) for c in order], "online_mission_time_s": float(mission),
                  "online_travel_time_s": float(travel)})


# -- next-best-smell ----------------------------------------------------------------------

def _normalised(values: np.ndarray, larger_is_better: bool) -> np.ndarray:
    """Linear utility in [0, 1] over the candidates (1 = best); constant values give 1."""
    lo, hi = float(values.min()), float(values.max())
    if hi - lo <= 1e-12:
        return np.ones_like(values, dtype=float)
    u = (values - lo) / (hi - lo)
    return u if larger_is_better else 1.0 - u


def _nbs_weights(opts: dict[str, Any]) -> dict[str, float]:
    """The criterion weights of next-best-smell: :data:`NBS_WEIGHTS` updated by ``opts["weights"]``."""
    _check_opts("next-best-smell", opts)
    w = dict(NBS_WEIGHTS)
    given = {} if opts.get("weights") is None else opts["weights"]
    if not isinstance(given, dict) or set(given) - set(w):
        raise GasbenchError(f"next-best-smell: weights must be a dict with keys among {sorted(w)}, got {given!r}")
    try:
        w.update({k: float(v) for k, v in given.items()})
    except (TypeError, ValueError):
        raise GasbenchError(f"next-best-smell: weights must be numbers, got {given!r}") from None
    if not all(math.isfinite(v) and v >= 0 for v in w.values()) or not 0 < sum(w.values()) < math.inf:
        raise GasbenchError(f"next-best-smell: weights must be finite, >= 0, not all zero and of a finite sum, "
                            f"got {w}")
    return w


def next_best_smell(problem: Problem, **opts: Any) -> Cover:
    """Next-best-smell: repeatedly go to the candidate of highest global utility.

    For the candidates that still add coverage, each criterion is mapped to a utility in
    [0, 1] over the current candidates (linear between the worst and the best value):
    travel time from the current pose [s] (less is better), information gain = number of
    newly seen free cells (more is better) and sensing time [s] (less is better; where
    every configuration takes the same time, as in the shipped scenarios, this criterion
    is the same for all and its weight changes nothing).  The
    global utility is their weighted sum — the Choquet integral of Polvara et al. with an
    additive measure — and the best candidate is visited (ties: the lowest index).

    Options:
        weights: ``{"travel": w_t, "gain": w_g, "sensing": w_s}`` (non-negative, not all
            zero; missing keys take :data:`NBS_WEIGHTS`).
    """
    w = _nbs_weights(opts)
    cost = np.asarray(problem.cost, dtype=float)

    def choose(env: InspectionEnv, info: dict[str, Any]) -> int | None:
        cand = np.flatnonzero(info["action_mask"])
        if cand.size == 0:
            return None
        travel = env.travel_times()[cand]
        gain = env.gains()[cand].astype(float)
        utility = (w["travel"] * _normalised(travel, larger_is_better=False)
                   + w["gain"] * _normalised(gain, larger_is_better=True)
                   + w["sensing"] * _normalised(cost[cand], larger_is_better=False))
        return int(cand[int(np.argmax(utility))])

    cover = rollout(problem, choose, "next-best-smell")
    cover.info["weights"] = w
    return cover


# -- lawnmower ------------------------------------------------------------------------------

def _spacing(name: str, value: Any, default: float = 1.0) -> float:
    """A lawnmower spacing [m]: ``value``, or ``default`` (the sensing radius) when None."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float, np.number))):
        raise GasbenchError(f"lawnmower: {name} must be a number of metres, got {value!r}")
    metres = default if value is None else float(value)
    if not (math.isfinite(metres) and metres > 0):
        raise GasbenchError(f"lawnmower: {name}: the spacing must be finite and > 0 m, got {metres}")
    return metres


def lawnmower_route(problem: Problem, lane_spacing_m: float | None = None,
                    stop_spacing_m: float | None = None) -> list[int]:
    """The predefined boustrophedon survey: candidates in visiting order.

    Lanes run along the longer side of the map, ``lane_spacing_m`` apart (default: the
    sensing radius r), the first half a spacing in from the edge; on every lane, in
    alternating directions, the robot stops every ``stop_spacing_m`` (default r), the
    first half a spacing in, on a free cell — and once in every free stretch of the lane
    too short to hold a regular stop — and scans every heading, starting with the lane
    direction and turning counter-clockwise.  Returns candidate indices (pose-graph nodes).
    """
    grid, graph = problem.grid, problem.graph
    H = graph.n_headings
    r_m = problem.scenario.sensing.radius_m
    lane_m = _spacing("lane_spacing_m", lane_spacing_m, r_m)
    stop_m = _spacing("stop_spacing_m", stop_spacing_m, r_m)
    d_lane = max(1, round(lane_m / grid.cell_size))
    d_stop = max(1, round(stop_m / grid.cell_size))
    free = grid.free
    rows, cols = grid.shape
    along_rows = cols >= rows  # lanes are rows (driving east/west) on a wide map
    n_lanes_dim, n_along = (rows, cols) if along_rows else (cols, rows)
    index = np.full(grid.shape, -1, dtype=np.int64)
    index[graph.cells[:, 0], graph.cells[:, 1]] = np.arange(graph.cells.shape[0])
    headings = 2 * np.pi * np.arange(H) / H
    route: list[int] = []
    for k, lane in enumerate(range(min(d_lane // 2, n_lanes_dim - 1), n_lanes_dim, d_lane)):
        line = free[lane, :] if along_rows else free[:, lane]
        forward = k % 2 == 0
        # lane direction: east/west for row lanes, north/south for column lanes
        yaw = (0.0 if forward else np.pi) if along_rows else (np.pi / 2 if forward else 3 * np.pi / 2)
        h0 = int(np.argmin(np.abs((headings - yaw + np.pi) % (2 * np.pi) - np.pi)))
        stops = [p for p in range(n_along) if line[p] and (p - d_stop // 2) % d_stop == 0]
        # free stretches without a regular stop get one in their middle
        pos = np.flatnonzero(line)
        if pos.size:
            runs = np.split(pos, np.flatnonzero(np.diff(pos) > 1) + 1)
            have = set(stops)
            stops += [int(run[run.size // 2]) for run in runs if not have.intersection(run.tolist())]
        stops.sort(reverse=not forward)
        for p in stops:
            r, c = (lane, p) if along_rows else (p, lane)
            i = int(index[r, c])
            route.extend(i * H + (h0 + j) % H for j in range(H))
    return route


def lawnmower(problem: Problem, **opts: Any) -> Cover:
    """The practitioners' lawnmower survey until every free cell is seen.

    The robot follows :func:`lawnmower_route` and skips scans that would see nothing new
    (the map says so in advance).  When the lanes are done, a clean-up pass visits the
    free cells still unseen in boustrophedon order and scans each from its own cell, in
    its best heading (with a blind zone, from the configuration that sees it and most
    else).  The survey stops as soon as every free cell is seen.

    Options:
        lane_spacing_m: distance between lanes [m] (default: the sensing radius).
        stop_spacing_m: distance between scan stops on a lane [m] (default: the radius).
    """
    _check_opts("lawnmower", opts)
    route = lawnmower_route(problem, opts.get("lane_spacing_m"), opts.get("stop_spacing_m"))
    H = problem.graph.n_headings
    cells = problem.cands.cells
    rows, cols = problem.grid.shape
    # clean-up order: boustrophedon over the free cells, along the same lanes
    if cols >= rows:
        key = cells[:, 0] * cols + np.where(cells[:, 0] % 2 == 0, cells[:, 1], cols - 1 - cells[:, 1])
    else:
        key = cells[:, 1] * rows + np.where(cells[:, 1] % 2 == 0, cells[:, 0], rows - 1 - cells[:, 0])
    cleanup = np.argsort(key, kind="stable")
    own_seen = problem.cands.geometry.min_range_cells <= 0  # a scan sees its own cell
    V = None if own_seen else problem.cands.V  # who sees each cell, needed only with a blind zone
    state = {"route": 0, "cleanup": 0}

    def choose(env: InspectionEnv, info: dict[str, Any]) -> int | None:
        mask = info["action_mask"]
        while state["route"] < len(route):
            c = route[state["route"]]
            state["route"] += 1
            if mask[c]:
                return c
        covered = env.covered
        gain = env.gains()
        while state["cleanup"] < cleanup.size:
            i = int(cleanup[state["cleanup"]])
            if not covered[i]:
                if own_seen:
                    own = i * H + np.arange(H)
                    return int(own[int(np.argmax(gain[own]))])
                # blind zone: the best of the configurations that see the cell
                seers = V.indices[V.indptr[i]:V.indptr[i + 1]]
                return int(seers[int(np.argmax(gain[seers]))])
            state["cleanup"] += 1
        return None

    cover = rollout(problem, choose, "lawnmower")
    cover.info["route_length"] = len(route)
    return cover


# -- random ---------------------------------------------------------------------------------

def _seed(opts: dict[str, Any]) -> int:
    """The random planner's seed (default 0), a whole number >= 0."""
    _check_opts("random", opts)
    seed = opts.get("seed", 0)
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise GasbenchError(f"random: seed must be a whole number >= 0, got {seed!r}")
    return int(seed)


def random_cover(problem: Problem, **opts: Any) -> Cover:
    """Random valid configurations: uniformly among those that still add coverage.

    Options:
        seed: seed of the planner's own generator (default 0); the rest of gasbench
            is unaffected.
    """
    seed = _seed(opts)
    rng = np.random.default_rng(int(seed))

    def choose(env: InspectionEnv, info: dict[str, Any]) -> int | None:
        cand = np.flatnonzero(info["action_mask"])
        return int(rng.choice(cand)) if cand.size else None

    cover = rollout(problem, choose, "random")
    cover.info["seed"] = int(seed)
    return cover
