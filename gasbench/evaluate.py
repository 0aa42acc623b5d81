"""Evaluation (paper §VI, Table I): random leaks, simulated inspection, outcomes.

A trial draws leak sources and a wind from its own generator, executes the plan in
the simulated world and scores each configuration:

* a source is **detected** if some configuration whose visible set contains the
  source's cell reads positive;
* a **false negative** is a configuration that covers a source yet reads negative;
* a **false positive** is a configuration that reads positive while covering no source.

False positives and negatives come only from the physics (plume drift into
neighbouring sectors, beams passing upwind of a leak, sensor noise): nothing is drawn
for the purpose.

Per source the evaluator also reports its **detection margin**: the largest column of
its own gas [ppm·m] on any beam of a configuration that covers it, divided by
``threshold - background``.  Below 1 no covering beam reaches the threshold on that
leak's gas alone, without help from noise or other leaks' gas (noise can still push a
beam just below the limit over it, or one just above it under); ``rate / margin`` is
the leak rate [g/s] at which the best covering beam would just reach the threshold (the
gas is linear in the rate).  It separates leaks too weak for the sensor from leaks the
plan looks past.

Randomness: trial *i* of a run with seed *S* uses
``default_rng([S + i, crc32(scenario name)])`` — one generator, passed down, used in a
fixed order (sources, rates, wind, then sensor noise).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import threading
import time
import zlib
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pandas as pd

from gasbench.errors import GasbenchError
from gasbench.gas import PlumeField, Source, Wind
from gasbench.grid import OccupancyGrid
from gasbench.plan import Plan
from gasbench.scenario import Scenario
from gasbench.sensor import TDLAS

if TYPE_CHECKING:
    from gasbench.candidates import Candidates
    from gasbench.sim.execute import Execution
    from gasbench.sim.world import World

__all__ = ["TrialSetup", "TrialResult", "trial_rng", "placement_cells", "idle_pipes", "draw_sources", "draw_trial",
           "draw_wind", "gas_map", "score", "run_trial", "score_execution", "run_trials", "trial_frames",
           "sensor_of", "sweep_options", "source_outcomes", "TrialFrames", "TRIAL_COLUMNS", "CONFIG_COLUMNS",
           "SOURCE_COLUMNS"]

TRIAL_COLUMNS = ["scenario", "planner", "seed", "trial", "sources", "detected", "missed", "false_positives",
                 "false_negatives", "positives", "configurations", "detection_rate", "mission_time_s",
                 "first_detection_s", "wind_speed_m_s", "wind_direction_deg", "stability", "wall_time_s",
                 "status", "error"]
CONFIG_COLUMNS = ["scenario", "planner", "seed", "trial", "step", "candidate", "x", "y", "yaw", "arrival_s",
                  "n_beams", "max_reading", "first_positive_s", "positive", "sources_covered", "false_positive",
                  "false_negative"]
SOURCE_COLUMNS = ["scenario", "planner", "seed", "trial", "source", "x", "y", "z", "rate_g_s", "covering",
                  "detected", "first_detection_s", "peak_plume_ppm_m", "margin", "rate_to_detect_g_s"]


def trial_rng(scenario: Scenario, seed: int) -> np.random.Generator:
    """The trial's generator, from the trial seed (>= 0) and a stable hash of the scenario name."""
    if int(seed) < 0:
        raise GasbenchError(f"trial seed must be a whole number >= 0, got {seed}")
    return np.random.default_rng([int(seed), zlib.crc32(scenario.name.encode())])


def sweep_options(scenario: Scenario) -> dict[str, object]:
    """The scenario's sweep keywords for :func:`gasbench.sim.execute.execute`: pan step
    [rad], raster rows [m] and aim height [m], so every caller scans alike."""
    se = scenario.sensing
    return {"sweep_step": math.radians(se.sweep_step_deg), "ground_ranges": se.ground_ranges_m,
            "aim_height": se.aim_height_m}


def sensor_of(scenario: Scenario) -> TDLAS:
    s = scenario.sensor
    return TDLAS(background_ppm_m=s.background_ppm_m, noise_std_ppm_m=s.noise_std_ppm_m,
                 threshold_ppm_m=s.threshold_ppm_m, max_range_m=s.max_range_m)


# -- source placement -------------------------------------------------------------------

def _pipe_points(pipes: Sequence[Sequence[tuple[float, float]]], spacing: float) -> np.ndarray:
    """Evenly spaced points along the pipe polylines, (n, 2) [m]: each segment is cut into
    equal pieces of at most ``spacing`` [m], with a point at the middle of each piece.

    Middles, not the pieces' ends: the runs' vertices sit at cell centres (as
    ``scenarios/make_maps.py`` draws them), so with a quarter-cell spacing every fourth
    end would lie on a cell edge, where the cell a leak belongs to (which configurations
    cover it, which wall it sits on) would be settled by rounding, not by its position.
    """
    pts = []
    for run in pipes:
        run = np.asarray(run, dtype=float)
        for a, b in itertools.pairwise(run):
            if not np.linalg.norm(b - a) > 0:
                continue  # a repeated point: no piece of pipe
            n = max(1, math.ceil(np.linalg.norm(b - a) / spacing))
            t = (np.arange(n) + 0.5) / n
            pts.append(a + t[:, None] * (b - a))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


EDGE_NUDGE_M = 1e-3  # [m] a leak on a cell edge is moved this far into a cell it may be in


def _off_edges(pts: np.ndarray, grid: OccupancyGrid, allowed: np.ndarray) -> np.ndarray:
    """``pts`` [m] with every point on a cell edge moved ``EDGE_NUDGE_M`` into a
    neighbouring cell where ``allowed``, so that the cell a leak belongs to follows from
    its position.  The side ``world_to_cell`` gives is tried first, then the other; a
    point on a cell corner tries the four cells round it in that order.  A pipe drawn on
    a wall face, the edge between a free and an occupied cell, keeps its points on the
    free side.  Points with no allowed side are returned as they are."""
    out = np.array(pts, dtype=float, copy=True)
    u = (out - np.asarray(grid.origin, dtype=float)) / grid.cell_size
    on_edge = np.abs(u - np.round(u)) <= 1e-9  # (n, 2): on a vertical / horizontal cell edge
    for i in np.flatnonzero(on_edge.any(axis=1)):
        signs = [(sx, sy) for sx in ((1.0, -1.0) if on_edge[i, 0] else (0.0,))
                 for sy in ((1.0, -1.0) if on_edge[i, 1] else (0.0,))]
        for sx, sy in signs:
            q = out[i] + EDGE_NUDGE_M * np.array([sx, sy])
            r, c = grid.world_to_cell(q[0], q[1])
            if grid.contains(r, c) and allowed[r, c]:
                out[i] = q
                break
    return out


def placement_cells(scenario: Scenario, grid: OccupancyGrid) -> np.ndarray:
    """Where leaks may be: ``(n, 2)`` world points [m] (cell centres or pipe points)."""
    src = scenario.gas.sources
    free = grid.free
    if src.placement == "uniform":
        rc = np.argwhere(free)
        x, y = grid.cell_to_world(rc[:, 0], rc[:, 1])
        return np.stack([x, y], axis=1)
    wall_adjacent = _wall_adjacent(grid)
    if src.pipes_only:
        pipes = scenario.load_pipes()
        if not pipes:
            raise GasbenchError(f"{scenario.path or scenario.name}: gas.sources.pipes_only needs map.pipes")
        return np.concatenate(_pipe_places(pipes, grid, wall_adjacent))
    rc = np.argwhere(wall_adjacent)
    x, y = grid.cell_to_world(rc[:, 0], rc[:, 1])
    return np.stack([x, y], axis=1)


def _wall_adjacent(grid: OccupancyGrid) -> np.ndarray:
    """``(rows, cols)`` bool: free cells with an occupied 4-neighbour (near_walls)."""
    occ = np.pad(grid.occupied, 1, constant_values=False)
    return grid.free & (occ[:-2, 1:-1] | occ[2:, 1:-1] | occ[1:-1, :-2] | occ[1:-1, 2:])


def _pipe_places(pipes: Sequence[Sequence[tuple[float, float]]], grid: OccupancyGrid,
                 wall_adjacent: np.ndarray) -> list[np.ndarray]:
    """Per pipe run, its leak places [m]: points every quarter cell, off the cell edges,
    in free cells beside a wall."""
    out = []
    for run in pipes:
        pts = _off_edges(_pipe_points([run], spacing=grid.cell_size / 4), grid, wall_adjacent)
        r, c = grid.world_to_cell(pts[:, 0], pts[:, 1])
        ok = grid.contains(r, c)
        ok[ok] &= wall_adjacent[r[ok], c[ok]]
        out.append(pts[ok])
    return out


def idle_pipes(scenario: Scenario, grid: OccupancyGrid) -> list[int]:
    """The pipe runs (indices into ``map.pipes``) on which no leak can be placed: none of
    their points is in a free cell beside a wall (a pipe off the map, or drawn away
    from the walls).  Empty unless the scenario places leaks on its pipes only."""
    src = scenario.gas.sources
    if not (src.pipes_only and src.placement == "near_walls"):
        return []
    places = _pipe_places(scenario.load_pipes(), grid, _wall_adjacent(grid))
    return [i for i, p in enumerate(places) if len(p) == 0]


def draw_sources(scenario: Scenario, grid: OccupancyGrid, rng: np.random.Generator,
                 places: np.ndarray | None = None) -> list[Source]:
    """Leak sources by the scenario's placement policy, at least ``min_spacing_m`` apart."""
    spec = scenario.gas.sources
    places = placement_cells(scenario, grid) if places is None else places
    if len(places) == 0:
        on_pipes = spec.pipes_only and spec.placement == "near_walls"
        raise GasbenchError(
            f"{scenario.path or scenario.name}: placement '{spec.placement}'"
            f"{f' (pipes only, map.pipes {scenario.map.pipes})' if on_pipes else ''} finds no cell for a source"
        )
    order = rng.permutation(len(places))
    chosen: list[np.ndarray] = []
    for k in order:
        p = places[k]
        if all(np.hypot(*(p - q)) >= spec.min_spacing_m for q in chosen):
            chosen.append(p)
            if len(chosen) == spec.count:
                break
    if len(chosen) < spec.count:
        raise GasbenchError(
            f"{scenario.path or scenario.name}: only {len(chosen)} of gas.sources.count = {spec.count} sources fit "
            f"gas.sources.min_spacing_m = {spec.min_spacing_m} m apart; lower one of them"
        )
    lo, hi = spec.rate_g_s
    rates = rng.uniform(lo, hi, size=len(chosen))
    return [Source(float(p[0]), float(p[1]), float(spec.height_m), float(q)) for p, q in zip(chosen, rates,
                                                                                              strict=True)]


@dataclasses.dataclass(frozen=True)
class TrialSetup:
    """What a trial draws before the robot moves."""

    seed: int
    sources: tuple[Source, ...]
    wind: Wind
    stability: str


def draw_trial(scenario: Scenario, grid: OccupancyGrid, seed: int, rng: np.random.Generator,
               places: np.ndarray | None = None) -> TrialSetup:
    sources = draw_sources(scenario, grid, rng, places)
    return TrialSetup(seed, tuple(sources), *draw_wind(scenario, rng))


def draw_wind(scenario: Scenario, rng: np.random.Generator) -> tuple[Wind, str]:
    """(wind [m/s, rad], Pasquill–Gifford class) of a trial, from the scenario's ranges."""
    w = scenario.gas.wind
    speed = float(rng.uniform(*w.speed_m_s))
    direction = math.radians(float(rng.uniform(*w.direction_deg)))
    stability = str(w.stability[int(rng.integers(len(w.stability)))])
    return Wind(speed, direction), stability


def unplaceable_trials(scenario: Scenario, grid: OccupancyGrid, seeds: Sequence[int],
                       places: np.ndarray | None = None) -> dict[int, str]:
    """The trial seeds whose leaks cannot be placed (count, spacing, no cell), with the
    reason.  Drawing a trial's leaks is cheap, so callers check every trial before
    planning: a setting no trial can satisfy is one error, not a failed row per trial."""
    places = placement_cells(scenario, grid) if places is None else places
    out: dict[int, str] = {}
    for s in seeds:
        try:
            draw_trial(scenario, grid, int(s), trial_rng(scenario, int(s)), places)
        except GasbenchError as exc:
            out[int(s)] = str(exc)
    return out


def field_of(scenario: Scenario, grid: OccupancyGrid, setup: TrialSetup) -> PlumeField:
    g = scenario.gas
    return PlumeField(setup.sources, setup.wind, setup.stability, min_wind_speed=g.min_wind_m_s,
                      sigma0=g.sigma0_m, occlusion=grid if g.line_of_sight else None,
                      virtual_source=g.virtual_source, sigma_v=g.sigma_v_m_s,
                      reflect_walls=g.walls_reflect)


def gas_map(scenario: Scenario, grid: OccupancyGrid, setup: TrialSetup) -> np.ndarray:
    """The trial's methane above ambient [ppm] at the centre of every cell, at the leaks'
    release height [m]: ``(rows, cols)``, 0 in cells the gas does not reach."""
    rows, cols = grid.shape
    rr, cc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    x, y = grid.cell_to_world(rr.ravel(), cc.ravel())
    pts = np.stack([x, y, np.full(x.size, scenario.gas.sources.height_m)], axis=1)
    return field_of(scenario, grid, setup).concentration(pts).reshape(rows, cols)


# -- scoring ----------------------------------------------------------------------------

def coverage_of_sources(cands, grid: OccupancyGrid, plan: Plan, sources: Sequence[Source]) -> np.ndarray:
    """``(steps, sources)`` bool: the configuration's visible set contains the source cell."""
    cell_index = np.full(grid.shape, -1, dtype=np.int64)
    cell_index[cands.cells[:, 0], cands.cells[:, 1]] = np.arange(cands.n_free)
    out = np.zeros((len(plan.steps), len(sources)), dtype=bool)
    for j, s in enumerate(sources):
        r, c = grid.world_to_cell(s.x, s.y)
        k = cell_index[r, c] if grid.contains(r, c) else -1
        if k < 0:
            continue
        for i, step in enumerate(plan.steps):
            out[i, j] = bool(np.any(cands.seen_by(step.candidate) == k))
    return out


def score(configurations: pd.DataFrame, covers: np.ndarray) -> dict[str, object]:
    """Table I counts from the per-configuration readings and source coverage."""
    positive = configurations["positive"].to_numpy(dtype=bool)
    covering = covers.any(axis=1)
    detected = (covers & positive[:, None]).any(axis=0)
    first = []
    for j in range(covers.shape[1]):
        hit = covers[:, j] & positive
        first.append(float(configurations["first_positive_s"].to_numpy()[hit].min()) if hit.any() else math.nan)
    return {
        "sources": int(covers.shape[1]), "detected": int(detected.sum()), "missed": int((~detected).sum()),
        "false_positives": int((positive & ~covering).sum()), "false_negatives": int((~positive & covering).sum()),
        "positives": int(positive.sum()), "configurations": len(positive),
        "detection_rate": float(detected.mean()) if covers.shape[1] else math.nan,
        "first_detection": first, "covering": covering, "positive": positive,
    }


def source_outcomes(peak: np.ndarray, covers: np.ndarray, sources: Sequence[Source], sensor: TDLAS,
                    first_detection: Sequence[float]) -> pd.DataFrame:
    """One row per source: coverage, detection and detection margin (module docstring).

    Args:
        peak: ``(steps, sources)`` the largest column of each source's own gas on a
            configuration's beams [ppm·m] (``Execution.peak_by_source``).
        covers: ``(steps, sources)`` bool, the configuration covers the source.
        first_detection: per source, the first positive covering reading [s] (NaN if none).
    """
    best = np.where(covers, peak, -np.inf).max(axis=0, initial=-np.inf)
    headroom = sensor.threshold_ppm_m - sensor.background_ppm_m
    rows = []
    for j, s in enumerate(sources):
        covered = int(covers[:, j].sum())
        p = float(best[j]) if covered else math.nan
        margin = (p / headroom if headroom > 0 else math.inf) if covered else math.nan
        rows.append({"source": j, "x": s.x, "y": s.y, "z": s.z, "rate_g_s": s.rate, "covering": covered,
                     "detected": not math.isnan(first_detection[j]), "first_detection_s": first_detection[j],
                     "peak_plume_ppm_m": p, "margin": margin,
                     "rate_to_detect_g_s": (s.rate / margin if margin > 0 else math.inf) if covered else math.nan})
    return pd.DataFrame(rows)


@dataclasses.dataclass(frozen=True, eq=False)
class TrialResult:
    row: dict[str, object]
    configurations: pd.DataFrame
    setup: TrialSetup
    execution: object  # gasbench.sim.execute.Execution
    sources: pd.DataFrame  # one row per source (SOURCE_COLUMNS)


def run_trial(scenario: Scenario, plan: Plan, cands: Candidates, world: World, seed: int, planner: str = "",
              places: np.ndarray | None = None) -> TrialResult:
    """One trial: draw leaks and wind from ``seed``, execute the plan, score it.

    Args:
        cands: the candidates the plan was made on (``PlanningResult.problem.cands``);
            their visible sets decide which configurations cover a leak.
        world: an open :func:`world_of` of the scenario.
        seed: the trial seed (>= 0, see :func:`trial_rng`).
        planner: the ``planner`` column (default: the plan's).
        places: :func:`placement_cells` of the scenario, if already computed.
    """
    from gasbench.sim.execute import execute

    t0 = time.perf_counter()
    rng = trial_rng(scenario, seed)
    setup = draw_trial(scenario, world.grid, seed, rng, places)
    field = field_of(scenario, world.grid, setup)
    ex = execute(plan, world, field, sensor_of(scenario), rng, **sweep_options(scenario))
    return score_execution(scenario, plan, cands, world.grid, setup, ex, planner, started=t0)


def score_execution(scenario: Scenario, plan: Plan, cands: Candidates, grid: OccupancyGrid, setup: TrialSetup,
                    execution: Execution, planner: str = "", started: float | None = None) -> TrialResult:
    """Score one execution of ``plan`` in the trial ``setup``: the trial row
    (TRIAL_COLUMNS but ``trial``), its configurations (CONFIG_COLUMNS but ``trial``) and
    its sources (SOURCE_COLUMNS but ``trial``), as :func:`run_trial` and
    ``gasbench simulate`` report them.

    Args:
        cands: the candidates the plan was made on; their visible sets decide which
            configurations cover a leak.
        execution: what :func:`gasbench.sim.execute.execute` returned for ``setup``.
        planner: the ``planner`` column (default: the plan's).
        started: ``time.perf_counter()`` [s] when the trial began; the row's
            ``wall_time_s`` runs from it to the end of scoring (NaN if None).
    """
    ex = execution
    sensor = sensor_of(scenario)
    covers = coverage_of_sources(cands, grid, plan, setup.sources)
    sc = score(ex.configurations, covers)
    conf = ex.configurations.copy()
    conf["sources_covered"] = covers.sum(axis=1)
    conf["false_positive"] = sc["positive"] & ~sc["covering"]
    conf["false_negative"] = ~sc["positive"] & sc["covering"]
    first = [v for v in sc["first_detection"] if not math.isnan(v)]
    seed = setup.seed
    row = {
        "scenario": scenario.name, "planner": planner or plan.planner, "seed": seed,
        **{k: sc[k] for k in ("sources", "detected", "missed", "false_positives", "false_negatives", "positives",
                              "configurations", "detection_rate")},
        "mission_time_s": ex.mission_time_s, "first_detection_s": min(first) if first else math.nan,
        "wind_speed_m_s": setup.wind.speed, "wind_direction_deg": math.degrees(setup.wind.direction),
        "stability": setup.stability,
        "wall_time_s": math.nan if started is None else time.perf_counter() - started, "status": "ok", "error": "",
    }
    src = source_outcomes(ex.peak_by_source, covers, setup.sources, sensor, sc["first_detection"])
    for col, val in (("scenario", scenario.name), ("planner", row["planner"]), ("seed", seed)):
        conf.insert(0, col, val)
        src.insert(0, col, val)
    return TrialResult(row, conf, setup, ex, src)


# -- many trials ------------------------------------------------------------------------

def world_of(scenario: Scenario, grid: OccupancyGrid) -> World:
    """The simulated world of a scenario (a context manager: ``with world_of(...) as world``)."""
    from gasbench.sim.world import World

    return World(grid, obstacle_height=scenario.map.obstacle_height_m,
                 unknown_is_obstacle=scenario.map.unknown_blocks_beam,
                 sensor_height=scenario.sensing.sensor_height_m)


def failed_row(scenario: Scenario, planner: str, seed: int, exc: BaseException, wall: float) -> dict[str, object]:
    row: dict[str, object] = dict.fromkeys(TRIAL_COLUMNS, math.nan)
    row.update({"scenario": scenario.name, "planner": planner, "seed": seed, "status": "error",
                "error": f"{type(exc).__name__}: {exc}", "wall_time_s": wall})
    return row


_LOCAL = threading.local()


def _worker_state() -> dict[str, object]:
    """This thread's trial state: world, plan, candidates, placement cells.

    Thread-local, because a Dask worker runs several tasks at once in one process;
    a worker process of ``run_trials`` runs its trials in one thread.
    """
    if not hasattr(_LOCAL, "state"):
        _LOCAL.state = {}
    return _LOCAL.state


def _worker_init(scenario: Scenario, plan: Plan, grid: OccupancyGrid, cands) -> None:
    places = placement_cells(scenario, grid)  # may raise: before the world is opened
    world = world_of(scenario, grid)
    world.__enter__()
    _worker_state().update(scenario=scenario, plan=plan, cands=cands, world=world, places=places)


def _worker_trial(seed: int, planner: str) -> tuple[dict[str, object], pd.DataFrame | None,
                                                   pd.DataFrame | None]:
    t0 = time.perf_counter()
    state = _worker_state()
    sc = state["scenario"]
    try:
        res = run_trial(sc, state["plan"], state["cands"], state["world"], seed, planner,
                        places=state["places"])
        return res.row, res.configurations, res.sources
    except (Exception, SystemExit) as exc:  # sys.exit() in library code fails the trial, not the run
        return failed_row(sc, planner, seed, exc, time.perf_counter() - t0), None, None


class TrialFrames(NamedTuple):
    """The tidy frames of a run, in seed order."""

    trials: pd.DataFrame          # one row per trial (TRIAL_COLUMNS)
    configurations: pd.DataFrame  # one row per trial x configuration (CONFIG_COLUMNS)
    sources: pd.DataFrame         # one row per trial x source (SOURCE_COLUMNS)


def run_trials(scenario: Scenario, plan: Plan, grid: OccupancyGrid, cands: Candidates, seeds: Sequence[int],
               planner: str = "", workers: int = 1,
               on_trial: Callable[[dict[str, object], pd.DataFrame | None, pd.DataFrame | None], None] | None = None,
               ) -> TrialFrames:
    """Run one trial per seed; returns the trial, configuration and source frames.

    Args:
        grid, cands: the grid and candidates the plan was made on
            (``PlanningResult.problem.grid`` and ``.cands``).
        seeds: trial seeds (>= 0); trial *k* of the frames is ``seeds[k - 1]``.
        planner: the frames' ``planner`` column (default: the plan's).
        workers: worker processes (1: in this process).

    ``on_trial(row, configurations_or_None, sources_or_None)`` is called as each trial
    finishes (for progress and incremental saving), in the order trials finish (see
    :func:`trial_frames` for trial order).  A trial that raises becomes a row with
    ``status = "error"``; the others go on.  With ``workers > 1`` trials run in worker
    processes, each with its own PyBullet world; results do not depend on the worker.
    """
    rows: dict[int, dict[str, object]] = {}
    confs: dict[int, pd.DataFrame] = {}
    srcs: dict[int, pd.DataFrame] = {}

    def take(seed: int, row, conf, src) -> None:
        rows[seed] = row
        if conf is not None:
            confs[seed] = conf
            srcs[seed] = src
        if on_trial is not None:
            on_trial(row, conf, src)

    if workers <= 1:
        _worker_init(scenario, plan, grid, cands)
        try:
            for s in seeds:
                take(s, *_worker_trial(int(s), planner))
        finally:
            state = _worker_state()
            state["world"].__exit__(None, None, None)
            state.clear()
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        ctx = mp.get_context("spawn")
        try:
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                                     initargs=(scenario, plan, grid, cands)) as pool:
                futs = {pool.submit(_worker_trial, int(s), planner): int(s) for s in seeds}
                for f in as_completed(futs):
                    take(futs[f], *f.result())
        except BrokenProcessPool:
            left = [int(s) for s in seeds if int(s) not in rows]
            raise GasbenchError(
                f"a trial worker process died, {len(left)} of {len(seeds)} trial(s) unfinished (seeds "
                f"{', '.join(map(str, left[:8]))}{', ...' if len(left) > 8 else ''}); workers are spawned and "
                "import the main script again, so a script that runs gasbench must keep its work under "
                "`if __name__ == \"__main__\":` (or run with workers=1 / --workers 1 to see the error)") from None
    return trial_frames(seeds, rows, confs, srcs)


def trial_frames(seeds: Sequence[int], rows: dict[int, dict[str, object]], confs: dict[int, pd.DataFrame],
                 srcs: dict[int, pd.DataFrame]) -> TrialFrames:
    """The trial, configuration and source frames of the trials finished so far (by seed,
    in any order), in trial order: trial k is ``seeds[k - 1]``, Table I's column k, also
    while earlier trials are still running."""
    number = {int(s): i + 1 for i, s in enumerate(seeds)}
    order = [int(s) for s in seeds if int(s) in rows]
    trials = pd.DataFrame([{**rows[s], "trial": number[s]} for s in order], columns=TRIAL_COLUMNS)

    def frame(parts: dict[int, pd.DataFrame], columns: list[str]) -> pd.DataFrame:
        frames = [parts[s].assign(trial=number[s]) for s in order if s in parts]
        return pd.concat(frames, ignore_index=True)[columns] if frames else pd.DataFrame(columns=columns)

    return TrialFrames(trials, frame(confs, CONFIG_COLUMNS), frame(srcs, SOURCE_COLUMNS))


def table1(trials: pd.DataFrame) -> str:
    """Paper Table I as Markdown: rows Gas Sources / Detected / False Positive / False Negative,
    a column per trial and Total, then the detection rate."""
    ok = trials[trials["status"] == "ok"]
    cols = [str(i + 1) for i in range(len(trials))]
    head = "| | " + " | ".join(cols) + " | Total |"
    sep = "|---|" + "---|" * (len(cols) + 1)

    def line(name: str, key: str) -> str:
        vals = ["–" if st != "ok" else str(int(v)) for v, st in zip(trials[key], trials["status"], strict=True)]
        total = int(ok[key].sum()) if len(ok) else 0
        return f"| {name} | " + " | ".join(vals) + f" | {total} |"

    lines = [head, sep, line("Gas Sources", "sources"), line("Detected", "detected"),
             line("False Positive", "false_positives"), line("False Negative", "false_negatives")]
    n_src = int(ok["sources"].sum()) if len(ok) else 0
    n_det = int(ok["detected"].sum()) if len(ok) else 0
    rate = f"{100 * n_det / n_src:.1f}%" if n_src else "n/a"
    failed = int((trials["status"] != "ok").sum())
    lines.append("")
    lines.append(f"Detection rate: {n_det}/{n_src} sources ({rate})"
                 + (f"; {failed} trial(s) failed" if failed else ""))
    return "\n".join(lines)
