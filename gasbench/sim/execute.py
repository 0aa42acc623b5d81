"""Execute a plan in the PyBullet world: drive, sweep, read (paper §VI).

The robot follows the plan kinematically, pose by pose along each step's pose path;
the mission clock adds t_c per forward move (√2·t_c diagonally) and t_r per rotation
step, exactly the pose-graph costs the planner used, so the executed mission time
equals the plan's.  At each configuration the pan joint sweeps the sector in fixed
angular steps; all beams of a sweep are cast in one ``rayTestBatch`` (an aimed sweep,
``aim_height``, casts a batch of level probes first, and more than
:data:`~gasbench.sim.robot.MAX_RAYS_PER_BATCH` rays take more batches); each beam's
methane integral [ppm·m] comes from the plume field and the TDLAS adds background and
noise from the trial's generator.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import time

import numpy as np
import pandas as pd

from gasbench.errors import GasbenchError, require_finite
from gasbench.gas import PlumeField, sum_over_sources
from gasbench.motion import forward_step, step_time
from gasbench.plan import Plan
from gasbench.sensor import TDLAS
from gasbench.sim.world import World

__all__ = ["Execution", "execute", "scan"]


@dataclasses.dataclass(frozen=True, eq=False)
class Execution:
    """What happened when a plan was executed.

    Attributes:
        beams: one entry per beam, arrays of equal length: ``step`` (plan step index),
            ``pan`` [rad, relative to the robot], ``origin`` (n, 3) [m], ``end`` (n, 3)
            [m], ``length`` [m], ``hit_body`` (-1 = nothing), ``hit_ground``,
            ``integral`` [ppm·m, gas only], ``integral_by_source`` (n, sources) [ppm·m,
            each leak's gas alone], ``reading`` [ppm·m, as the TDLAS reports],
            ``time_s`` (mission clock at the beam) [s].
        configurations: one row per plan step: ``step``, ``candidate``, ``x``, ``y``,
            ``yaw``, ``arrival_s``, ``n_beams``, ``max_reading`` [ppm·m], ``positive``,
            ``first_positive_s`` (NaN if none).
        trajectory: ``(m, 4)`` poses visited: time [s], x [m], y [m], yaw [rad].
        mission_time_s: the clock at the return to the start [s].
        peak_by_source: ``(steps, sources)`` the largest column of each leak's own gas
            on a step's beams [ppm·m].
        timings: wall time per stage [s]: ``motion``, ``sweeps`` (joint moves and ray
            casts), ``integration`` (plume beam integrals), ``sensor``.
    """

    beams: dict[str, np.ndarray]
    configurations: pd.DataFrame
    trajectory: np.ndarray
    mission_time_s: float
    peak_by_source: np.ndarray
    timings: dict[str, float] = dataclasses.field(default_factory=dict)

    def beams_frame(self) -> pd.DataFrame:
        """The beams as a tidy frame (one row per beam; vectors split into columns)."""
        b = self.beams
        return pd.DataFrame({
            "step": b["step"], "time_s": b["time_s"], "pan_rad": b["pan"],
            "origin_x": b["origin"][:, 0], "origin_y": b["origin"][:, 1], "origin_z": b["origin"][:, 2],
            "end_x": b["end"][:, 0], "end_y": b["end"][:, 1], "end_z": b["end"][:, 2],
            "length_m": b["length"], "hit_body": b["hit_body"], "hit_ground": b["hit_ground"],
            "integral_ppm_m": b["integral"], "reading_ppm_m": b["reading"],
        })


def _edge_time(a: tuple[int, int, int], b: tuple[int, int, int], plan: Plan) -> float:
    """Pose-graph cost of one step a→b of a pose path [s] (validated)."""
    (r0, c0, h0), (r1, c1, h1) = a, b
    H = plan.sensing["n_headings"]
    if (r0, c0) == (r1, c1):
        d = (h1 - h0) % H
        if d not in (1, H - 1):
            raise GasbenchError(f"plan path jumps from heading {h0} to {h1} at cell ({r0}, {c0})")
    elif h0 != h1:
        raise GasbenchError(f"plan path moves and turns at once from {a} to {b}")
    else:
        step = forward_step(h0, H)
        if step is None:
            raise GasbenchError(f"plan path step {a} -> {b} moves along heading {h0} ({360 * h0 / H:g}°), off the "
                                "45° lattice; the robot moves only along headings that are multiples of 45°")
        if (r1 - r0, c1 - c0) != step:
            raise GasbenchError(f"plan path step {a} -> {b} is not a forward move along heading {h0}")
    return step_time(a, b, plan.motion["move_time_s"], plan.motion["rotate_time_s"])


def _check_sensing(plan: Plan, sensor: TDLAS) -> tuple[float, float, float]:
    """The plan's radius [m], field of view [rad] and sensing time [s], checked: the radius
    within the instrument's reach (as a scenario's radius must be), the time >= 0 s."""
    se = plan.sensing
    h = se["n_headings"]
    if isinstance(h, bool) or not isinstance(h, numbers.Integral) or h < 4 or h % 4:
        raise GasbenchError(f"plan sensing.n_headings = {h!r} is not allowed; expected a positive multiple of 4")
    radius = require_finite("plan sensing.radius_m", se["radius_m"])
    if not 0 < radius <= sensor.max_range_m:
        raise GasbenchError(f"plan sensing.radius_m = {radius:g} m is not allowed; expected a radius > 0 m and at "
                            f"most the sensor's max_range_m = {sensor.max_range_m:g} m (its longest usable beam)")
    fov = require_finite("plan sensing.fov_rad", se["fov_rad"])
    ts = require_finite("plan sensing.sensing_time_s", se["sensing_time_s"])
    if ts < 0:
        raise GasbenchError(f"plan sensing.sensing_time_s = {ts:g} s is not allowed; expected a time >= 0 s")
    return radius, fov, ts


def _check_pose(pose: tuple[int, ...], key: str, grid, n_headings: int) -> tuple[int, int, int]:
    """``pose`` as (row, col, heading), or an error naming ``key`` unless it is a free cell
    of ``grid`` with a heading in [0, n_headings)."""
    ok = (isinstance(pose, tuple | list) and len(pose) == 3
          and all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in pose))
    if not ok:
        raise GasbenchError(f"plan {key} = {pose!r} is not a pose; expected (row, col, heading), 3 whole numbers")
    r, c, h = (int(v) for v in pose)
    rows, cols = grid.shape
    if not (0 <= r < rows and 0 <= c < cols):
        raise GasbenchError(f"plan {key} = {(r, c, h)} is off the grid executed on: it has {rows} rows x {cols} "
                            "columns (0 <= row < rows, 0 <= col < cols)")
    if not grid.free[r, c]:
        what = "an obstacle" if grid.occupied[r, c] else "an unknown cell"
        raise GasbenchError(f"plan {key} = {(r, c, h)} is on {what} of the grid executed on; "
                            "every pose of a path must be a free cell")
    if not 0 <= h < n_headings:
        raise GasbenchError(f"plan {key} = {(r, c, h)} has heading {h}; expected 0 <= heading < "
                            f"n_headings = {n_headings}")
    return r, c, h


def _check_route(plan: Plan, grid) -> None:
    """Before the mission: every pose of every path is a free cell of ``grid``; step 1's
    path starts at the plan's start pose, every later one where the previous step ended,
    each ends at its step's pose and moves along pose-graph edges (no corner cutting); the
    return path runs from the last step back to the start; each step's candidate is the
    one of its pose."""
    H = int(plan.sensing["n_headings"])
    s = plan.start
    start = _check_pose((s["row"], s["col"], s["heading"]), "start pose (start.row, start.col, start.heading)",
                        grid, H)
    legs = [(f"steps[{i}].path", step.path, (step.row, step.col, step.heading), f"step {i + 1}'s pose")
            for i, step in enumerate(plan.steps)]
    if plan.steps:
        legs.append(("return_path", plan.return_path, start, "the start pose"))
    here, there = start, "the start pose"
    for key, path, goal, goal_name in legs:
        if not path:
            raise GasbenchError(f"plan {key} is empty; expected the poses from {here} ({there}) to {goal} "
                                f"({goal_name}), both included")
        poses = [_check_pose(pose, f"{key}[{k}]", grid, H) for k, pose in enumerate(path)]
        if poses[0] != here:
            raise GasbenchError(f"plan {key}[0] = {poses[0]} is not where the robot is: a path starts at the "
                                f"previous pose, here {here} ({there})")
        if poses[-1] != tuple(goal):
            raise GasbenchError(f"plan {key}[{len(poses) - 1}] = {poses[-1]} is not {tuple(goal)} ({goal_name}): "
                                "a path ends at its step's pose")
        for k in range(1, len(poses)):
            try:
                _edge_time(poses[k - 1], poses[k], plan)
            except GasbenchError as exc:
                raise GasbenchError(f"plan {key}[{k}]: {exc}") from None
            (r0, c0, _), (r1, c1, _) = poses[k - 1], poses[k]
            if r0 != r1 and c0 != c1 and not (grid.free[r1, c0] and grid.free[r0, c1]):
                raise GasbenchError(f"plan {key}[{k}]: the diagonal move {poses[k - 1]} -> {poses[k]} cuts the "
                                    "corner of a cell that is not free")
        here, there = tuple(goal), goal_name
    # Each step's candidate is its pose's: the free cells numbered row by row
    # (gasbench.candidates), free index x H + heading (the paths ended at the poses, so
    # every pose is a free cell here).
    free_rank = np.cumsum(grid.free.ravel()).reshape(grid.shape) - 1
    for i, step in enumerate(plan.steps):
        expected = int(free_rank[step.row, step.col]) * H + step.heading
        if step.candidate != expected:
            raise GasbenchError(f"plan steps[{i}].candidate = {step.candidate} is not the candidate of its pose "
                                f"(row {step.row}, col {step.col}, heading {step.heading}) on this grid: "
                                f"{expected}, its free-cell index x {H} + heading")


def scan(robot, fov: float, radius: float, sweep_step: float, tilt: float | None = None,
         ground_ranges: tuple[float, ...] | None = None, aim_height: float | None = None) -> list:
    """The sweeps of one configuration from the robot's pose: one pan sweep of ``fov``
    [rad] per raster row (``ground_ranges`` [m], each capped at ``radius`` [m]), or a
    single row reaching ``radius`` at ``tilt`` [rad]; beams aimed at ``aim_height`` [m]
    where a surface is in range (see :meth:`gasbench.sim.robot.Robot.sweep`)."""
    if ground_ranges:
        return [robot.sweep(center=0.0, fov=fov, step=sweep_step, max_range=min(g, radius), aim_height=aim_height)
                for g in ground_ranges]
    return [robot.sweep(center=0.0, fov=fov, step=sweep_step, max_range=radius, tilt=tilt, aim_height=aim_height)]


def execute(plan: Plan, world: World, field: PlumeField, sensor: TDLAS, rng: np.random.Generator,
            sweep_step: float = math.radians(1.0), tilt: float | None = None,
            ground_ranges: tuple[float, ...] | None = None, aim_height: float | None = None) -> Execution:
    """Run ``plan`` in ``world``: follow the pose paths, sweep every configuration.

    Args:
        sweep_step: pan increment [rad] of the sweeps.
        tilt: beam tilt [rad] (positive = down); ``None`` = the beam meets the ground at
            the sensing radius.
        ground_ranges: a raster of pan sweeps, one per entry: the horizontal distance
            [m] at which that row's beams meet the floor (its tilt follows from the
            sensor height).  ``None`` = one row meeting the floor at the sensing radius
            (the paper's single sweep).  Overrides ``tilt``.
        aim_height: aim beams that meet a wall or machine within range at this height
            [m] (see :meth:`gasbench.sim.robot.Robot.sweep`); ``None`` = fixed tilts.

    Deterministic for a given generator state: the only randomness is the sensor noise.
    """
    grid = world.grid
    if list(grid.shape) != list(plan.grid["shape"]) or abs(grid.cell_size - plan.grid["cell_size"]) > 1e-9:
        raise GasbenchError(
            f"plan was made on a {plan.grid['shape']} grid of {plan.grid['cell_size']} m cells, "
            f"the world has {list(grid.shape)} of {grid.cell_size} m"
        )
    made_on = plan.grid.get("fingerprint")
    if made_on is not None and made_on != grid.fingerprint():
        raise GasbenchError(  # same size, but other obstacles or another origin
            f"plan was made on grid {made_on}, the world's grid is {grid.fingerprint()} "
            f"(origin {grid.origin} m); plan on the world's own map"
        )
    radius, fov, ts = _check_sensing(plan, sensor)
    _check_route(plan, grid)
    robot = world.robot
    headings = 2 * math.pi * np.arange(plan.sensing["n_headings"]) / plan.sensing["n_headings"]
    clock = 0.0
    traj: list[tuple[float, float, float, float]] = []

    def go(path: tuple[tuple[int, int, int], ...]) -> None:
        nonlocal clock
        for k, pose in enumerate(path):
            if k:
                clock += _edge_time(path[k - 1], pose, plan)
            r, c, h = pose
            x, y = grid.cell_to_world(r, c)
            traj.append((clock, float(x), float(y), float(headings[h])))
        r, c, h = path[-1]
        x, y = grid.cell_to_world(r, c)
        robot.set_pose(float(x), float(y), float(headings[h]))

    parts: dict[str, list[np.ndarray]] = {k: [] for k in
                                          ("step", "pan", "origin", "end", "length", "hit_body", "hit_ground",
                                           "time_s")}
    rows = []
    t_motion = t_sweeps = 0.0
    for i, step in enumerate(plan.steps):
        t0 = time.perf_counter()
        go(step.path)
        t1 = time.perf_counter()
        arrival = clock
        sweeps = scan(robot, fov, radius, sweep_step, tilt, ground_ranges, aim_height)
        t_motion += t1 - t0
        t_sweeps += time.perf_counter() - t1
        n = sum(sw.n_beams for sw in sweeps)
        parts["step"].append(np.full(n, i))
        parts["time_s"].append(arrival + np.arange(n) / max(n - 1, 1) * ts)
        for key in ("pan", "origin", "end", "length", "hit_body", "hit_ground"):
            parts[key].extend(getattr(sw, key) for sw in sweeps)
        clock += ts
        rows.append({"step": i, "candidate": step.candidate, "x": step.x, "y": step.y, "yaw": step.yaw,
                     "arrival_s": arrival, "n_beams": n})
    if plan.steps:
        go(plan.return_path)
    beams = {k: (np.concatenate(v) if v else np.zeros((0, 3) if k in ("origin", "end") else 0))
             for k, v in parts.items()}
    t2 = time.perf_counter()
    per_source = (field.source_integrals(beams["origin"], beams["end"]) if beams["step"].size
                  else np.zeros((0, len(field.sources))))
    integral = sum_over_sources(per_source)
    beams["integral_by_source"] = per_source
    t3 = time.perf_counter()
    reading = sensor.read(integral, rng)
    beams["integral"] = integral
    beams["reading"] = reading
    conf = pd.DataFrame(rows, columns=["step", "candidate", "x", "y", "yaw", "arrival_s", "n_beams"])
    positive_beam = sensor.positive(reading)
    steps = beams["step"]
    conf["max_reading"] = _step_max(reading, steps, len(conf))
    if len(conf):
        first = np.full(len(conf), np.nan)
        for i in np.unique(steps[positive_beam]):
            first[i] = beams["time_s"][(steps == i) & positive_beam].min()
        conf["first_positive_s"] = first
    else:
        conf["first_positive_s"] = np.zeros(0)
    conf["positive"] = sensor.positive(conf["max_reading"].to_numpy())
    timings = {"motion": t_motion, "sweeps": t_sweeps, "integration": t3 - t2,
               "sensor": time.perf_counter() - t3}
    return Execution(beams=beams, configurations=conf, trajectory=np.asarray(traj).reshape(-1, 4),
                     mission_time_s=clock, peak_by_source=_step_max(per_source, steps, len(conf)),
                     timings=timings)


def _step_max(values: np.ndarray, steps: np.ndarray, n_steps: int) -> np.ndarray:
    """``(n_steps, ...)``: the largest of ``values`` over each step's beams (0 for a step
    without beams); ``steps`` is the sorted step index of each beam."""
    out = np.zeros((n_steps, *values.shape[1:]))
    if steps.size and n_steps:
        starts = np.searchsorted(steps, np.arange(n_steps))
        has = np.diff(np.append(starts, steps.size)) > 0
        out[has] = np.maximum.reduceat(values, starts[has], axis=0)
    return out
