"""``gasbench/Inspection-v0``: choose the next sensing configuration of a gas inspection.

The environment wraps one planning :class:`~gasbench.pipeline.Problem` (grid,
candidates, pose graph, start pose) so that any policy — learned, online, next-best-view
— can be scored on the same scenarios, metrics and seeds as the offline planners.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gasbench.errors import GasbenchError
from gasbench.pipeline import Problem, load_problem
from gasbench.planners.reduce import visibility_matrix
from gasbench.scenario import Scenario, load_scenario

__all__ = ["InspectionEnv"]

#: Values of the ``occupancy`` observation layer.
FREE, OCCUPIED, UNKNOWN = 0, 1, 2


class InspectionEnv(gym.Env[dict[str, np.ndarray], np.int64]):
    """Plan a remote gas inspection one sensing configuration at a time (Arain et al. 2015).

    The robot starts at the scenario's start pose.  Each action names a candidate
    sensing configuration (pose + sector); the robot drives there along the shortest
    path of the pose graph (paper Fig. 3) and sweeps the sector.  The episode ends when
    every free cell of the map has been seen, which is exactly the constraint ``V x >= 1``
    of the set-cover planners (paper Eq. 1).

    Made with ``gym.make("gasbench/Inspection-v0", scenario="indoor", ...)``; arguments:

    * ``scenario``: a scenario name (``indoor``, ``outdoor``, ``random-12``, ...), a path
      to a scenario YAML or a :class:`~gasbench.scenario.Scenario`;
    * ``problem``: a prebuilt :class:`~gasbench.pipeline.Problem` (skips building the
      candidates; ``scenario`` is then ignored);
    * ``sim``: ``False`` (default, for learning): geometric coverage only, no physics,
      no gas; ``True``: every sweep is cast in the PyBullet world against a Gaussian-plume
      methane field whose leaks and wind are drawn from the reset seed, so readings,
      detections, false positives and false negatives are those of ``gasbench run``;
    * ``render_mode``: ``None`` or ``"rgb_array"``.

    ## Action Space

    ``Discrete(n_candidates)``.  Action ``c`` is candidate ``c`` = pose-graph node ``c``:
    free cell ``c // |Θ|`` (row-major order of the free cells) at heading ``c % |Θ|``
    (heading ``h`` points ``2πh/|Θ|`` counter-clockwise from east).

    ``info["action_mask"]`` (``int8``, one per candidate; also :meth:`action_masks`)
    is 1 for candidates that still see at least one unseen free cell.  **A masked action
    is legal**: the robot drives there and sweeps, the time is charged, nothing new is
    covered and ``info["masked"]`` is ``True``.  An action that is not an integer in
    ``0 .. n-1`` (a Python or numpy integer, or a 0-d integer array; not a bool, a float
    or a list) raises :class:`~gasbench.errors.GasbenchError`; so does stepping before
    :meth:`reset` or after the episode terminated, and asking the policy helpers
    (:meth:`action_masks`, :meth:`gains`, :meth:`travel_times`, ``visited``, ...) before
    the first :meth:`reset`.

    ## Observation Space

    A ``Dict`` of grid-shaped layers (row 0 = the southern row, as in
    :mod:`gasbench.grid`) and the pose:

    * ``coverage``: ``Box(0, 1, (rows, cols), uint8)``, 1 where a free cell has been seen;
    * ``positives``: ``Box(0, 1, (rows, cols), uint8)``, 1 where a cell lies in the
      sector of a configuration that read positive (always 0 with ``sim=False``);
    * ``occupancy``: ``Box(0, 2, (rows, cols), uint8)``, the static map: 0 free,
      1 occupied, 2 unknown;
    * ``pose``: ``MultiDiscrete([rows, cols, |Θ|])``, the robot's (row, col, heading).

    ## Rewards

    ``reward = −(travel time + sensing time)`` of the step [s], so the return of a
    complete episode is minus the mission time.  On the step that completes the
    coverage the **return to the start pose** is charged too, so that the return equals
    ``−Plan.mission_time_s`` of a plan visiting the same configurations in the same
    order (mission time includes the return, paper §V), provided the plan's last step
    is the one that completes the coverage.  That holds in any order for an irredundant
    cover (every configuration sees a cell no other one does).  A plan with steps that
    see nothing new by the time they come (a lawnmower's or random plan, re-ordered by
    the tour) ends the episode at the step that completes the coverage, before the plan
    ends.  The named terms are in
    ``info["reward_terms"]``: ``travel`` [−s], ``sensing`` [−s], ``return`` [−s]; they
    sum to the reward.

    ## Episode End

    * **Termination**: every free cell has been seen (coverage fraction 1).
    * **Truncation**: none in the environment itself; use ``gym.make(...,
      max_episode_steps=N)`` (Gymnasium's ``TimeLimit``).  Masked actions add no
      coverage, so an unmasked policy needs a step limit.

    ``info`` after every reset and step: ``action_mask``, ``coverage`` (fraction of free
    cells seen), ``new_cells``, ``mission_time_s`` [s], ``travel_time_s`` [s],
    ``sensing_time_s`` [s], ``steps``, ``masked``, ``reward_terms``, ``positive`` (this
    sweep read positive), ``max_reading_ppm_m`` (highest reading of the sweep [ppm·m];
    ``None`` without simulation), ``sources``, ``detections`` (sources detected so far),
    ``detection_rate`` (``None`` without sources), ``false_positives``,
    ``false_negatives`` (Table I counts so far, see :mod:`gasbench.evaluate`),
    ``trial_seed``.

    ## Randomness

    The map, candidates and start are fixed by the scenario.  With ``sim=True`` the leak
    sources, wind and sensor noise come from ``trial_rng(scenario, trial_seed)``
    (:mod:`gasbench.evaluate`), where ``trial_seed`` is the ``seed`` given to
    :meth:`reset`, or else drawn from ``self.np_random`` at reset.  Trial seed *S*
    therefore reproduces the trial of ``gasbench run`` whose ``seed`` column is *S*
    (with ``--seed 0``, its trial *S* + 1).  ``step`` never touches
    ``self.np_random``.

    ## Version History

    * v0: initial version (gasbench 0.1).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(self, scenario: str | os.PathLike[str] | Scenario = "indoor", *, problem: Problem | None = None,
                 sim: bool = False, render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise GasbenchError(f"render_mode must be None or one of {self.metadata['render_modes']}, "
                                f"got {render_mode!r}")
        if problem is None:
            if isinstance(scenario, Scenario):
                sc = scenario
            elif isinstance(scenario, (str, os.PathLike)):
                sc = load_scenario(scenario)
            else:
                raise GasbenchError(f"scenario must be a name, a path or a Scenario, got {type(scenario).__name__}")
            problem = load_problem(sc)
        elif not isinstance(problem, Problem):
            raise GasbenchError(f"problem must be a gasbench.pipeline.Problem, got {type(problem).__name__}")
        self.problem = problem
        self.scenario = problem.scenario
        if not isinstance(sim, (bool, np.bool_)):
            raise GasbenchError(f"sim must be True or False, got {sim!r}")
        self.sim = bool(sim)
        self.render_mode = render_mode
        grid, cands, graph = problem.grid, problem.cands, problem.graph
        self._shape = grid.shape
        self._H = graph.n_headings
        self._cells = cands.cells
        self._occupancy = np.full(grid.shape, FREE, dtype=np.uint8)
        self._occupancy[grid.occupied] = OCCUPIED
        self._occupancy[grid.unknown] = UNKNOWN
        # V as the planners read it (no stored zeros, no duplicates), for any problem given
        self._V = visibility_matrix(cands.V)
        self._VT = self._V.T.tocsr()
        rows, cols = grid.shape
        layer = spaces.Box(0, 1, shape=grid.shape, dtype=np.uint8)
        self.observation_space = spaces.Dict({
            "coverage": layer,
            "positives": spaces.Box(0, 1, shape=grid.shape, dtype=np.uint8),
            "occupancy": spaces.Box(0, 2, shape=grid.shape, dtype=np.uint8),
            "pose": spaces.MultiDiscrete(np.array([rows, cols, self._H], dtype=np.int64)),
        })
        self.action_space = spaces.Discrete(cands.n)
        # simulation parts (opened lazily at the first reset with sim=True)
        self._world: Any = None
        self._places: np.ndarray | None = None
        self._cell_index = np.full(grid.shape, -1, dtype=np.int64)
        self._cell_index[self._cells[:, 0], self._cells[:, 1]] = np.arange(cands.n_free)
        self._started = False
        self._done = False

    # -- Gymnasium API ------------------------------------------------------------------
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start a new inspection at the scenario's start pose.

        Args:
            seed: seeds ``self.np_random``; with ``sim=True`` also the trial seed.
            options: ``{"start": node}`` starts at another pose-graph node.
        """
        if options is not None and not isinstance(options, Mapping):
            raise GasbenchError(f"reset options must be a dict (e.g. {{'start': 0}}) or None, got {options!r}")
        if seed is not None and (isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer))
                                 or seed < 0):
            raise GasbenchError(f"reset seed must be None or a whole number >= 0, got {seed!r}")
        super().reset(seed=None if seed is None else int(seed))  # Gymnasium takes Python ints only
        opts = dict(options or {})
        start = opts.pop("start", self.problem.start)
        if opts:
            raise GasbenchError(f"unknown reset option(s) {sorted(opts, key=str)}; allowed: ['start']")
        if isinstance(start, np.ndarray) and start.ndim == 0:
            start = start[()]
        if (isinstance(start, (bool, np.bool_)) or not isinstance(start, (int, np.integer))
                or not 0 <= int(start) < self.problem.graph.n_nodes):
            raise GasbenchError(f"reset option start must be a pose-graph node (an integer, not a bool) in "
                                f"0..{self.problem.graph.n_nodes - 1}, got {start!r}")
        self._start = int(start)
        self.trial_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        cands = self.problem.cands
        self._covered = np.zeros(cands.n_free, dtype=bool)
        self._positive_cells = np.zeros(cands.n_free, dtype=bool)
        self._gain = np.diff(self._VT.indptr).astype(np.int64)  # unseen cells each candidate sees
        self._pose = self._start
        self._trajectory: list[int] = [self._start]
        self._visited: list[int] = []
        self._visit_positive: list[bool] = []
        self._travel = 0.0
        self._sensing = 0.0
        self._route: tuple[np.ndarray, np.ndarray] | None = None
        self._fp = self._fn = 0
        self._sources: tuple[Any, ...] = ()
        self._source_cell = np.zeros(0, dtype=np.int64)
        self._detected = np.zeros(0, dtype=bool)
        if self.sim:
            self._reset_sim()
        self._started = True
        self._done = False
        info = self._info(new_cells=0, masked=False, terms={"travel": 0.0, "sensing": 0.0, "return": 0.0},
                          positive=False, max_reading=math.nan)
        return self._obs(), info

    def step(self, action: int | np.integer) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Drive to configuration ``action`` along the shortest pose path and sweep it."""
        if not self._started:
            raise GasbenchError("call reset() before step()")
        if self._done:
            raise GasbenchError("the episode has terminated (every free cell is covered); call reset()")
        c = self._check_action(action)
        # 1. travel
        nodes = self.route_to(c)
        travel = float(self._routes()[0][c])  # Dijkstra's distance of exactly this path
        self._trajectory.extend(nodes[1:])
        self._pose = c
        # 2. sense
        sensing = float(self.problem.cost[c])
        masked = self._gain[c] <= 0
        seen = self._VT.indices[self._VT.indptr[c]:self._VT.indptr[c + 1]]  # cells candidate c sees
        new = seen[~self._covered[seen]]
        self._covered[new] = True
        if new.size:  # candidates that saw the new cells lose them from their gain
            self._gain -= np.bincount(self._V[new].indices, minlength=self._gain.size)
        positive, max_reading = self._sense(c, seen) if self.sim else (False, math.nan)
        self._visited.append(c)
        self._visit_positive.append(positive)
        # 3. reward terms, termination
        terminated = bool(self._covered.all())
        back = 0.0
        if terminated:
            self._route = None
            ret = self.route_to(self._start)
            back = float(self._routes()[0][self._start])
            self._trajectory.extend(ret[1:])
            self._done = True
        self._travel += travel + back
        self._sensing += sensing
        self._route = None
        terms = {"travel": -travel, "sensing": -sensing, "return": -back}
        reward = float(sum(terms.values()))
        info = self._info(new_cells=int(new.size), masked=bool(masked), terms=terms, positive=positive,
                          max_reading=max_reading)
        return self._obs(), reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the map, seen cells, visited sectors (green = positive), path, robot."""
        if self.render_mode != "rgb_array":
            return None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import PatchCollection
        from matplotlib.figure import Figure
        from matplotlib.patches import Wedge

        from gasbench.plots import plot_grid

        grid = self.problem.grid
        rows, cols = grid.shape
        fig = Figure(figsize=(6.4, max(2.0, 6.4 * rows / max(cols, 1) + 0.6)), dpi=80)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        seen = np.zeros(grid.shape, dtype=bool)
        covered = getattr(self, "_covered", np.zeros(self.problem.cands.n_free, dtype=bool))
        seen[self._cells[covered, 0], self._cells[covered, 1]] = True
        plot_grid(grid, ax, seen=seen)
        geometry = self.problem.cands.geometry
        radius = self.scenario.sensing.radius_m
        wedges, colors = [], []
        for c, pos in zip(getattr(self, "_visited", []), getattr(self, "_visit_positive", []), strict=True):
            r, col, h = self.problem.graph.pose(c)
            x, y = grid.cell_to_world(r, col)
            yaw = math.degrees(float(geometry.headings[h]))
            fov = math.degrees(geometry.fov)
            wedges.append(Wedge((float(x), float(y)), radius, yaw - fov / 2, yaw + fov / 2))
            colors.append("#2ca02c" if pos else "#3b7dd8")
        if wedges:
            ax.add_collection(PatchCollection(wedges, facecolor="none", edgecolor=colors, linewidth=0.8,
                                              alpha=0.6))
        traj = getattr(self, "_trajectory", [self.problem.start])
        rc = np.array([self.problem.graph.pose(v)[:2] for v in traj], dtype=float)
        x, y = grid.cell_to_world(rc[:, 0], rc[:, 1])
        ax.plot(x, y, color="#e07b00", linewidth=1.2)
        r, col, h = self.problem.graph.pose(getattr(self, "_pose", self.problem.start))
        px, py = grid.cell_to_world(r, col)
        yaw = float(geometry.headings[h])
        ax.plot([px], [py], marker="o", color="k", markersize=6)
        ax.annotate("", xy=(px + grid.cell_size * 2 * math.cos(yaw), py + grid.cell_size * 2 * math.sin(yaw)),
                    xytext=(float(px), float(py)), arrowprops={"arrowstyle": "-|>", "color": "k"})
        ax.set_xlim(grid.extent[0], grid.extent[1])
        ax.set_ylim(grid.extent[2], grid.extent[3])
        cov = float(covered.mean()) if covered.size else 1.0
        ax.set_title(f"{self.scenario.name}: {len(getattr(self, '_visited', []))} configurations, "
                     f"coverage {100 * cov:.0f}%, {self._travel + self._sensing if self._started else 0.0:.0f} s",
                     fontsize=9)
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        """Close the PyBullet world (if one was opened); safe to call twice."""
        if self._world is not None:
            self._world.close()
            self._world = None
        super().close()

    # -- helpers for policies -----------------------------------------------------------
    def action_masks(self) -> np.ndarray:
        """``int8`` mask of the candidates that still add coverage (sb3-contrib convention)."""
        self._need_reset("action_masks()")
        return (self._gain > 0).astype(np.int8)

    def gains(self) -> np.ndarray:
        """Number of still unseen free cells each candidate would see (the information gain)."""
        self._need_reset("gains()")
        return self._gain.copy()

    def travel_times(self) -> np.ndarray:
        """Shortest travel time [s] from the current pose to every candidate pose."""
        self._need_reset("travel_times()")
        return self._routes()[0].copy()

    def route_to(self, node: int) -> list[int]:
        """Pose-graph nodes of the shortest path from the current pose to ``node``."""
        self._need_reset("route_to()")
        _, pred = self._routes()
        return self.problem.graph.path(pred, self._pose, int(node))

    @property
    def pose_node(self) -> int:
        """Current pose-graph node of the robot."""
        self._need_reset("pose_node")
        return self._pose

    @property
    def visited(self) -> list[int]:
        """Configurations swept so far, in order."""
        self._need_reset("visited")
        return list(self._visited)

    @property
    def covered(self) -> np.ndarray:
        """``(n_free,)`` bool: which free cells (free-cell index order) have been seen."""
        self._need_reset("covered")
        return self._covered.copy()

    @property
    def coverage(self) -> float:
        """Fraction of free cells seen so far."""
        self._need_reset("coverage")
        return float(self._covered.mean()) if self._covered.size else 1.0

    @property
    def mission_time_s(self) -> float:
        """Travel + sensing time so far [s] (with the return once the episode ended)."""
        self._need_reset("mission_time_s")
        return self._travel + self._sensing

    # -- internals ----------------------------------------------------------------------
    def _need_reset(self, what: str) -> None:
        """The episode state exists from the first :meth:`reset` on; before it, say so."""
        if not self._started:
            raise GasbenchError(f"call reset() before {what}: there is no episode yet")

    def _routes(self) -> tuple[np.ndarray, np.ndarray]:
        if self._route is None:
            dist, pred = self.problem.graph.shortest(np.array([self._pose]))
            self._route = (dist[0], pred[0])
        return self._route

    def _check_action(self, action: Any) -> int:
        """The candidate index of ``action``: a Python or numpy integer (or a 0-d integer
        array, as ``Discrete`` accepts) in ``0 .. n-1``; a bool, float, list, string or a
        larger array is refused."""
        n = self.action_space.n
        a = action[()] if isinstance(action, np.ndarray) and action.ndim == 0 else action
        if isinstance(a, (bool, np.bool_)) or not isinstance(a, (int, np.integer)):
            raise GasbenchError(f"action must be an integer candidate index in 0..{n - 1} (an int or numpy "
                                f"integer; not a bool, float or list), got {action!r}")
        if not 0 <= int(a) < n:
            raise GasbenchError(f"action {action!r} is not a candidate index in 0..{n - 1}")
        return int(a)

    def _obs(self) -> dict[str, np.ndarray]:
        coverage = np.zeros(self._shape, dtype=np.uint8)
        coverage[self._cells[self._covered, 0], self._cells[self._covered, 1]] = 1
        positives = np.zeros(self._shape, dtype=np.uint8)
        positives[self._cells[self._positive_cells, 0], self._cells[self._positive_cells, 1]] = 1
        r, c, h = self.problem.graph.pose(self._pose)
        return {"coverage": coverage, "positives": positives, "occupancy": self._occupancy.copy(),
                "pose": np.array([r, c, h], dtype=np.int64)}

    def _info(self, *, new_cells: int, masked: bool, terms: dict[str, float], positive: bool,
              max_reading: float) -> dict[str, Any]:
        n_src = len(self._sources)
        detected = int(self._detected.sum())
        return {
            "action_mask": self.action_masks(), "coverage": self.coverage, "new_cells": new_cells,
            "mission_time_s": self.mission_time_s, "travel_time_s": self._travel, "sensing_time_s": self._sensing,
            "steps": len(self._visited), "masked": masked, "reward_terms": dict(terms),
            "positive": bool(positive), "max_reading_ppm_m": None if math.isnan(max_reading) else max_reading,
            "sources": n_src, "detections": detected, "detection_rate": detected / n_src if n_src else None,
            "false_positives": self._fp, "false_negatives": self._fn, "trial_seed": self.trial_seed,
        }

    # -- simulation ---------------------------------------------------------------------
    def _reset_sim(self) -> None:
        from gasbench.evaluate import draw_trial, field_of, placement_cells, sensor_of, trial_rng, world_of

        grid = self.problem.grid
        if self._world is None:
            world = world_of(self.scenario, grid)
            world.__enter__()
            self._world = world
            self._places = placement_cells(self.scenario, grid)
            self._sensor = sensor_of(self.scenario)
        self._trial_rng = trial_rng(self.scenario, self.trial_seed)
        setup = draw_trial(self.scenario, grid, self.trial_seed, self._trial_rng, self._places)
        self._setup = setup
        self._field = field_of(self.scenario, grid, setup)
        self._sources = setup.sources
        cells = []
        for s in setup.sources:
            r, c = grid.world_to_cell(s.x, s.y)
            cells.append(int(self._cell_index[r, c]) if grid.contains(r, c) else -1)
        self._source_cell = np.array(cells, dtype=np.int64)
        self._detected = np.zeros(len(cells), dtype=bool)

    def _sense(self, c: int, seen: np.ndarray) -> tuple[bool, float]:
        """One configuration's sweeps in the PyBullet world, read by the TDLAS; updates the
        Table I counts."""
        from gasbench.evaluate import sweep_options
        from gasbench.sim.execute import scan

        grid = self.problem.grid
        r, col, h = self.problem.graph.pose(c)
        x, y = grid.cell_to_world(r, col)
        geometry = self.problem.cands.geometry
        robot = self._world.robot
        robot.set_pose(float(x), float(y), float(geometry.headings[h]))
        sweeps = scan(robot, geometry.fov, self.scenario.sensing.radius_m, **sweep_options(self.scenario))
        integral = self._field.beam_integral(np.concatenate([sw.origin for sw in sweeps]),
                                             np.concatenate([sw.end for sw in sweeps]))
        reading = self._sensor.read(integral, self._trial_rng)
        max_reading = float(reading.max()) if reading.size else 0.0
        positive = bool(self._sensor.positive(max_reading))
        covers = np.isin(self._source_cell, seen) & (self._source_cell >= 0)
        if positive:
            self._positive_cells[seen] = True
            self._detected |= covers
            if not covers.any():
                self._fp += 1
        elif covers.any():
            self._fn += 1
        return positive, max_reading
