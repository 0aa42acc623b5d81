"""Plans: the ordered sensing configurations, the pose paths between them, the times.

A plan is what a robot executes: from its start pose it drives along the pose path to
configuration 1, sweeps it, drives on to configuration 2, ..., and returns to the start.
Mission time = travel time + Σ sensing time (paper §V).

JSON schema ``gasbench.plan/1`` (all angles in radians, positions in metres, world
frame of the planning grid)::

    {"schema": "gasbench.plan/1",
     "scenario": str, "planner": str, "tour_method": str,
     "planner_options": {option: value},  # what the planner was given, keys sorted; files without it: {}
     "grid": {"file": "grid.yaml" | null, "fingerprint": str | null, "shape": [rows, cols],
              "cell_size": float, "origin": [x, y]},
     "sensing": {"n_headings": int, "radius_m": float, "fov_rad": float, "sensing_time_s": float,
                 "min_range_m": float},   # blind zone [m]; 0 = the paper's model; files without it: 0
     "motion": {"move_time_s": float, "rotate_time_s": float},
     "start": {"x", "y", "yaw", "row", "col", "heading"},
     "steps": [{"candidate": int, "row", "col", "heading", "x", "y", "yaw",
                "fov_rad", "radius_m", "travel_time_s", "sensing_time_s",
                "arrival_s", "path": [[row, col, heading], ...]}],
     "return_path": [[row, col, heading], ...], "return_time_s": float,
     "totals": {"travel_time_s", "sensing_time_s", "mission_time_s"},
     "bounds": {"cover_lower_bound_s": float | null, "cover_objective_s": float, "cover_status": str,
                "tour_lower_bound_s": float | null, "tour_optimal": bool, "selected": int},
     "timings": {stage: seconds}}

``planner_options`` are the keyword options the planner ran with (``--planner-option``,
a sweep spec's ``planner_options``, ``plan_scenario(cover_options=...)``), as JSON
values (numpy values as numbers and lists, anything else as its ``repr``); :meth:`Plan.load`
checks that it is a JSON object.

``bounds`` reports what the planners proved (a bound that is not finite is written as
null; ``selected`` is the number of configurations); :meth:`Plan.load` only checks that
it is a JSON object, since nothing downstream reads it.

Each ``path`` runs from the previous pose (the start, for step 1) to the step's pose,
both included.

:meth:`Plan.load` checks the whole form and names the file, the key path (e.g.
``steps[3].path[0]``) and what is allowed: each key once, no unknown keys (``totals``,
``sensing.min_range_m`` and ``grid.file`` may be left out); finite numbers; times >= 0 s
(``move_time_s`` > 0); ``n_headings`` a positive multiple of 4; ``fov_rad`` in
(0, 2*pi]; ``radius_m`` > 0 (whether the sensor reaches that far is checked when the
plan is executed, against the scenario's ``sensor.max_range_m``); poses
``[row, col, heading]`` on the ``grid.shape`` with 0 <= heading < n_headings; paths
non-empty, each step's ending at the step's pose.  :func:`gasbench.sim.execute.execute`
then checks the poses against the grid it runs on (free cells, connected paths).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import numbers
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from gasbench.candidates import Candidates
    from gasbench.grid import OccupancyGrid
    from gasbench.motion import PoseGraph
    from gasbench.planners.cover import Cover
    from gasbench.planners.tour import Tour

from gasbench.errors import GasbenchError, did_you_mean, json_value, read_text
from gasbench.motion import step_time

__all__ = ["SCHEMA", "Plan", "Step", "build_plan"]

SCHEMA = "gasbench.plan/1"


@dataclasses.dataclass(frozen=True)
class Step:
    """One sensing configuration of the plan, with the path that leads to it."""

    candidate: int
    row: int
    col: int
    heading: int
    x: float
    y: float
    yaw: float
    fov_rad: float
    radius_m: float
    travel_time_s: float
    sensing_time_s: float
    arrival_s: float
    path: tuple[tuple[int, int, int], ...]


@dataclasses.dataclass(frozen=True)
class Plan:
    """An executable inspection plan (see the module docstring for the JSON form)."""

    scenario: str
    planner: str
    tour_method: str
    grid: dict[str, Any]
    sensing: dict[str, Any]
    motion: dict[str, Any]
    start: dict[str, Any]
    steps: tuple[Step, ...]
    return_path: tuple[tuple[int, int, int], ...]
    return_time_s: float
    bounds: dict[str, Any]
    timings: dict[str, float]
    planner_options: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def travel_time_s(self) -> float:
        return float(sum(s.travel_time_s for s in self.steps) + self.return_time_s)

    @property
    def sensing_time_s(self) -> float:
        return float(sum(s.sensing_time_s for s in self.steps))

    @property
    def mission_time_s(self) -> float:
        return self.travel_time_s + self.sensing_time_s

    @property
    def candidates(self) -> np.ndarray:
        return np.array([s.candidate for s in self.steps], dtype=np.int64)

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema": SCHEMA,
            "scenario": self.scenario, "planner": self.planner, "tour_method": self.tour_method,
            "planner_options": _key_sorted(self.planner_options), "grid": self.grid, "sensing": self.sensing,
            "motion": self.motion, "start": self.start,
            "steps": [{**dataclasses.asdict(s), "path": [list(p) for p in s.path]} for s in self.steps],
            "return_path": [list(p) for p in self.return_path], "return_time_s": self.return_time_s,
            "totals": {"travel_time_s": self.travel_time_s, "sensing_time_s": self.sensing_time_s,
                       "mission_time_s": self.mission_time_s},
            "bounds": self.bounds, "timings": self.timings,
        }

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1))
        return path

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "plan") -> Plan:
        """The plan in ``d`` (the JSON form, see the module docstring), validated in full:
        a :class:`GasbenchError` names ``where``, the key path (e.g. ``steps[3].path[0]``),
        the value and what is allowed."""
        if not isinstance(d, dict):
            raise GasbenchError(f"{where}: not a valid gasbench plan (a JSON object is needed, got "
                                f"{type(d).__name__})")
        if d.get("schema") != SCHEMA:
            raise GasbenchError(f"{where}: schema {d.get('schema')!r} is not {SCHEMA!r}")
        v = _Validator(where)
        v.keys("", d, _TOP_KEYS, optional=("totals", "planner_options"))
        for key in ("scenario", "planner", "tour_method"):
            v.string(key, d[key])
        rows, cols = v.grid(d["grid"])
        shape = (rows, cols)
        n_headings = v.sensing(d["sensing"])
        v.keys("motion", d["motion"], ("move_time_s", "rotate_time_s"))
        v.number("motion.move_time_s", d["motion"]["move_time_s"], low=0.0, strict=True, unit="s")
        v.number("motion.rotate_time_s", d["motion"]["rotate_time_s"], low=0.0, unit="s")
        st = d["start"]
        v.keys("start", st, ("x", "y", "yaw", "row", "col", "heading"))
        for key in ("x", "y", "yaw"):
            v.number(f"start.{key}", st[key])
        v.pose("start", [st["row"], st["col"], st["heading"]], n_headings, shape,
               parts=("start.row", "start.col", "start.heading"))
        if not isinstance(d["steps"], list):
            raise v.fail("steps", d["steps"], "a list of steps (each a JSON object), [] for none")
        steps = tuple(v.step(i, s, n_headings, shape) for i, s in enumerate(d["steps"]))
        return_path = v.path("return_path", d["return_path"], n_headings, shape)
        return_time = v.number("return_time_s", d["return_time_s"], low=0.0, unit="s")
        if "totals" in d:
            totals = d["totals"]
            v.keys("totals", totals, ("travel_time_s", "sensing_time_s", "mission_time_s"))
            for key, value in totals.items():
                v.number(f"totals.{key}", value, low=0.0, unit="s")
        v.consistent(d, steps, return_path, return_time)
        if not isinstance(d["bounds"], dict):
            raise v.fail("bounds", d["bounds"], "a JSON object (the planners' bounds)")
        v.keys("planner_options", d.get("planner_options", {}), ())
        v.keys("timings", d["timings"], ())
        for key, value in d["timings"].items():
            v.number(f"timings.{key}", value, low=0.0, unit="s")
        return cls(
            scenario=d["scenario"], planner=d["planner"], tour_method=d["tour_method"], grid=d["grid"],
            sensing=d["sensing"], motion=d["motion"], start=d["start"], steps=steps,
            return_path=return_path, return_time_s=return_time, bounds=d["bounds"], timings=d["timings"],
            planner_options=d.get("planner_options", {}),
        )

    @classmethod
    def load(cls, path: str | Path) -> Plan:
        """The plan in ``path``: a ``plan.json``, or a folder holding one (what ``gasbench
        plan --out`` and ``gasbench run`` write)."""
        path = Path(path)
        if path.is_dir():
            if not (path / "plan.json").is_file():
                raise GasbenchError(f"{path}: the plan file is a folder, and it holds no plan.json; give a "
                                    "plan.json, or the folder `gasbench plan --out` or `gasbench run` wrote")
            path = path / "plan.json"
        text = read_text(path, "plan file")
        try:
            data = json.loads(text, object_pairs_hook=_unique_keys)
        except json.JSONDecodeError as exc:
            raise GasbenchError(f"{path}: not JSON ({exc})") from None
        except _DuplicateKeyError as exc:
            raise GasbenchError(f"{path}: not a valid gasbench plan: key {exc.args[0]!r} is given twice "
                                "in one JSON object (each key once)") from None
        except RecursionError:
            raise GasbenchError(f"{path}: not a valid gasbench plan (JSON nested too deeply)") from None
        return cls.from_dict(data, where=str(path))


# -- validation of the JSON form ---------------------------------------------------------

_TOP_KEYS = ("schema", "scenario", "planner", "tour_method", "grid", "sensing", "motion", "start", "steps",
             "return_path", "return_time_s", "bounds", "timings")
_STEP_KEYS = tuple(f.name for f in dataclasses.fields(Step))


class _DuplicateKeyError(Exception):
    pass


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKeyError(key)
        out[key] = value
    return out


def _short(value: Any) -> str:
    """``value`` as JSON (as the file spells it), cut to 80 characters."""
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


class _Validator:
    """Checks of the plan JSON; every error names the file, the key path and what is allowed."""

    def __init__(self, where: str) -> None:
        self.where = where

    def fail(self, key: str, value: Any, allowed: str) -> GasbenchError:
        return GasbenchError(f"{self.where}: not a valid gasbench plan: {key} = {_short(value)} is not allowed; "
                             f"expected {allowed}")

    def keys(self, key: str, value: Any, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> None:
        """``value`` is a JSON object with the ``required`` keys and no others but
        ``optional`` (``required = ()`` and no ``optional``: any keys)."""
        name = key or "the plan"
        if not isinstance(value, dict):
            raise self.fail(key, value, f"a JSON object with keys {', '.join(required)}" if required
                            else "a JSON object")
        missing = [k for k in required if k not in value]
        if missing:
            raise GasbenchError(f"{self.where}: not a valid gasbench plan: {name} has no "
                                f"{', '.join(map(repr, missing))} (needs {', '.join(required)})")
        if required or optional:
            allowed = (*required, *optional)
            for k in value:
                if k not in allowed:
                    full = f"{key}.{k}" if key else str(k)
                    raise GasbenchError(f"{self.where}: not a valid gasbench plan: unknown key {full!r}"
                                        f"{did_you_mean(str(k), allowed)}; allowed: {', '.join(allowed)}")

    def string(self, key: str, value: Any, nullable: bool = False) -> None:
        if not (isinstance(value, str) or (nullable and value is None)):
            raise self.fail(key, value, "a string or null" if nullable else "a string")

    def number(self, key: str, value: Any, low: float | None = None, strict: bool = False,
               high: float | None = None, unit: str = "") -> float:
        """A finite JSON number within the bounds (``low`` excluded when ``strict``)."""
        u = f" {unit}" if unit else ""
        if low is None:
            allowed = "a finite number"
        elif high is None:
            allowed = f"a finite number {'>' if strict else '>='} {low:g}{u}"
        else:
            allowed = f"a finite number in {'(' if strict else '['}{low:g}, {high:g}]{u}"
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.fail(key, value, allowed)
        x = float(value)
        if not math.isfinite(x) or (low is not None and (x <= low if strict else x < low)) \
                or (high is not None and x > high):
            raise self.fail(key, value, allowed)
        return x

    def integer(self, key: str, value: Any, low: int, high: int | None = None, allowed: str = "") -> int:
        """A JSON whole number in ``[low, high)``."""
        allowed = allowed or (f"a whole number >= {low}" if high is None else f"a whole number in [{low}, {high})")
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise self.fail(key, value, allowed)
        if value < low or (high is not None and value >= high):
            raise self.fail(key, value, allowed)
        return int(value)

    def grid(self, g: Any) -> tuple[int, int]:
        """The grid reference; returns rows and cols."""
        self.keys("grid", g, ("fingerprint", "shape", "cell_size", "origin"), optional=("file",))
        self.string("grid.file", g.get("file"), nullable=True)
        self.string("grid.fingerprint", g["fingerprint"], nullable=True)
        shape = g["shape"]
        if not (isinstance(shape, list | tuple) and len(shape) == 2):
            raise self.fail("grid.shape", shape, "[rows, cols], two whole numbers >= 1")
        rows = self.integer("grid.shape[0]", shape[0], 1)
        cols = self.integer("grid.shape[1]", shape[1], 1)
        self.number("grid.cell_size", g["cell_size"], low=0.0, strict=True, unit="m")
        origin = g["origin"]
        if not (isinstance(origin, list | tuple) and len(origin) == 2):
            raise self.fail("grid.origin", origin, "[x, y], two finite numbers [m]")
        for k, o in enumerate(origin):
            self.number(f"grid.origin[{k}]", o)
        return rows, cols

    def sensing(self, se: Any) -> int:
        """The sensing section; returns n_headings."""
        self.keys("sensing", se, ("n_headings", "radius_m", "fov_rad", "sensing_time_s"), optional=("min_range_m",))
        h = se["n_headings"]
        if isinstance(h, bool) or not isinstance(h, numbers.Integral) or h < 4 or h % 4:
            raise self.fail("sensing.n_headings", h, "a positive multiple of 4 (the robot drives along its "
                            "heading, so the four grid directions must be headings)")
        radius = self.radius("sensing.radius_m", se["radius_m"])
        self.fov("sensing.fov_rad", se["fov_rad"])
        self.number("sensing.sensing_time_s", se["sensing_time_s"], low=0.0, unit="s")
        if "min_range_m" in se:
            m = se["min_range_m"]
            self.number("sensing.min_range_m", m, low=0.0, unit="m")
            if m >= radius:
                raise self.fail("sensing.min_range_m", m, f"a blind zone >= 0 m and below radius_m = {radius:g} m")
        return int(h)

    def radius(self, key: str, value: Any) -> float:
        """A sensing radius [m], > 0."""
        return self.number(key, value, low=0.0, strict=True, unit="m")

    def fov(self, key: str, value: Any) -> float:
        return self.number(key, value, low=0.0, strict=True, high=2 * math.pi + 1e-9, unit="rad (up to 2*pi)")

    def pose(self, key: str, value: Any, n_headings: int, shape: tuple[int, int],
             parts: tuple[str, str, str] | None = None) -> tuple[int, int, int]:
        """A pose ``[row, col, heading]`` on the plan's grid."""
        if not (isinstance(value, list | tuple) and len(value) == 3):
            raise self.fail(key, value, f"a pose [row, col, heading] of 3 whole numbers (0 <= heading < "
                            f"n_headings = {n_headings})")
        names = parts or (f"{key}[0] (row)", f"{key}[1] (col)", f"{key}[2] (heading)")
        r = self.integer(names[0], value[0], 0, shape[0],
                         f"a row in [0, {shape[0]}) (grid.shape = {list(shape)}: rows, cols)")
        c = self.integer(names[1], value[1], 0, shape[1],
                         f"a column in [0, {shape[1]}) (grid.shape = {list(shape)}: rows, cols)")
        h = self.integer(names[2], value[2], 0, n_headings,
                         f"a heading in [0, {n_headings}) (sensing.n_headings = {n_headings})")
        return r, c, h

    def path(self, key: str, value: Any, n_headings: int, shape: tuple[int, int]) -> tuple[tuple[int, int, int], ...]:
        if not (isinstance(value, list | tuple) and value):
            raise self.fail(key, value, "a non-empty list of poses [row, col, heading]")
        return tuple(self.pose(f"{key}[{k}]", p, n_headings, shape) for k, p in enumerate(value))

    def consistent(self, d: dict[str, Any], steps: tuple[Step, ...], return_path: tuple[tuple[int, int, int], ...],
                   return_time: float) -> None:
        """The fields a plan repeats agree with what they repeat: the start's and each
        step's pose in the world frame with its cell and heading, a step's candidate with
        its heading, its sensor settings with ``sensing``, its travel time with its path
        (t_r per rotation, t_c per move, √2 t_c diagonally), its arrival with the clock,
        and ``totals`` with the steps."""
        se, mo, g = d["sensing"], d["motion"], d["grid"]
        H, size, (ox, oy) = se["n_headings"], g["cell_size"], g["origin"]

        def same(a: float, b: float) -> bool:
            return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-6)

        def walked(path: tuple[tuple[int, int, int], ...]) -> float:
            return sum(step_time(a, b, mo["move_time_s"], mo["rotate_time_s"]) for a, b in itertools.pairwise(path))

        def check(key: str, value: float, expected: float, why: str) -> None:
            if not same(value, expected):
                raise self.fail(key, value, f"{expected:.10g} ({why})")

        def framed(key: str, pose: dict[str, Any]) -> None:  # x, y, yaw against row, col, heading
            r, c, h = pose["row"], pose["col"], pose["heading"]
            check(f"{key}.x", pose["x"], ox + (c + 0.5) * size, f"the centre of column {c} [m]")
            check(f"{key}.y", pose["y"], oy + (r + 0.5) * size, f"the centre of row {r} [m]")
            check(f"{key}.yaw", pose["yaw"], 2 * math.pi * h / H, f"heading {h} of {H} [rad]")

        framed("start", d["start"])
        clock = 0.0
        for i, st in enumerate(steps):
            key = f"steps[{i}]"
            if st.candidate % H != st.heading:
                raise self.fail(f"{key}.candidate", st.candidate, f"a candidate of heading {st.heading}: "
                                f"free-cell index x n_headings + heading, so candidate % {H} = {st.heading}")
            framed(key, dataclasses.asdict(st))
            for name in ("fov_rad", "radius_m", "sensing_time_s"):
                check(f"{key}.{name}", getattr(st, name), se[name], f"sensing.{name}")
            check(f"{key}.travel_time_s", st.travel_time_s, walked(st.path), f"the time of {key}.path [s]")
            clock += st.travel_time_s
            check(f"{key}.arrival_s", st.arrival_s, clock, "the mission clock: the travel and sensing before [s]")
            clock += st.sensing_time_s
        check("return_time_s", return_time, walked(return_path), "the time of return_path [s]")
        totals = d.get("totals", {})
        travel = sum(st.travel_time_s for st in steps) + return_time
        sensing = sum(st.sensing_time_s for st in steps)
        for name, expected in (("travel_time_s", travel), ("sensing_time_s", sensing),
                               ("mission_time_s", travel + sensing)):
            if name in totals:
                check(f"totals.{name}", totals[name], expected, "the sum over the steps [s]")

    def step(self, i: int, s: Any, n_headings: int, shape: tuple[int, int]) -> Step:
        key = f"steps[{i}]"
        self.keys(key, s, _STEP_KEYS)
        self.integer(f"{key}.candidate", s["candidate"], 0)
        pose = self.pose(key, [s["row"], s["col"], s["heading"]], n_headings, shape,
                         parts=(f"{key}.row", f"{key}.col", f"{key}.heading"))
        for k in ("x", "y", "yaw"):
            self.number(f"{key}.{k}", s[k])
        self.fov(f"{key}.fov_rad", s["fov_rad"])
        self.radius(f"{key}.radius_m", s["radius_m"])
        for k in ("travel_time_s", "sensing_time_s", "arrival_s"):
            self.number(f"{key}.{k}", s[k], low=0.0, unit="s")
        path = self.path(f"{key}.path", s["path"], n_headings, shape)
        if path[-1] != pose:
            raise self.fail(f"{key}.path[{len(path) - 1}]", list(path[-1]),
                            f"the step's own pose [row, col, heading] = {list(pose)} (a path ends at its step)")
        return Step(**{**s, "path": path})


def build_plan(
    *,
    scenario: str,
    grid: OccupancyGrid,
    cands: Candidates,
    graph: PoseGraph,
    cover: Cover,
    tour: Tour,
    start_node: int,
    dist_pred: tuple[np.ndarray, np.ndarray],
    tour_nodes: np.ndarray,
    sensing_time: float,
    radius_m: float,
    grid_file: str | None = None,
    timings: dict[str, float] | None = None,
    planner_options: dict[str, Any] | None = None,
) -> Plan:
    """Assemble a :class:`Plan` from the stages' outputs.

    Args:
        planner_options: the options the planner ran with (recorded as JSON values).
        tour_nodes: pose-graph node of each tour node (index 0 = the start pose).
        dist_pred: (distances, predecessors) from :meth:`PoseGraph.shortest` over
            ``tour_nodes`` as sources.
    """
    _, pred = dist_pred
    H = graph.n_headings
    order = list(tour.order)
    steps = []
    clock = 0.0
    prev = 0
    headings = cands.geometry.headings

    def walk(a: int, b: int) -> tuple[tuple[tuple[int, int, int], ...], float]:
        nodes = graph.path(pred[a], int(tour_nodes[a]), int(tour_nodes[b]))
        return tuple(graph.pose(v) for v in nodes), graph.path_time(nodes)

    for t in order[1:]:
        path, travel = walk(prev, t)
        node = int(tour_nodes[t])
        r, c, h = graph.pose(node)
        x, y = grid.cell_to_world(r, c)
        clock += travel
        steps.append(Step(candidate=node, row=r, col=c, heading=h, x=float(x), y=float(y),
                          yaw=float(headings[h]), fov_rad=float(cands.geometry.fov), radius_m=float(radius_m),
                          travel_time_s=travel, sensing_time_s=float(sensing_time), arrival_s=clock, path=path))
        clock += sensing_time
        prev = t
    ret_path, ret_time = walk(prev, 0) if steps else (((graph.pose(start_node)),), 0.0)
    sr, sc, sh = graph.pose(start_node)
    sx, sy = grid.cell_to_world(sr, sc)
    return Plan(
        scenario=scenario, planner=str(cover.planner), tour_method=str(tour.method),
        grid={"file": grid_file, "fingerprint": grid.fingerprint(), "shape": list(grid.shape),
              "cell_size": grid.cell_size, "origin": list(grid.origin)},
        sensing={"n_headings": H, "radius_m": float(radius_m), "fov_rad": float(cands.geometry.fov),
                 "sensing_time_s": float(sensing_time),
                 "min_range_m": float(cands.geometry.min_range_cells * grid.cell_size)},
        motion={"move_time_s": graph.move_time, "rotate_time_s": graph.rotate_time},
        start={"x": float(sx), "y": float(sy), "yaw": float(headings[sh]), "row": sr, "col": sc, "heading": sh},
        steps=tuple(steps), return_path=tuple(ret_path), return_time_s=float(ret_time),
        bounds={"cover_lower_bound_s": _finite(cover.lower_bound), "cover_objective_s": cover.objective,
                "cover_status": str(cover.status), "tour_lower_bound_s": _finite(tour.lower_bound),
                "tour_optimal": bool(tour.optimal), "selected": int(cover.n_selected)},
        timings=dict(timings or {}), planner_options=json_value(dict(planner_options or {})),
    )


def _key_sorted(value: Any) -> Any:
    """``value`` with every mapping's keys in sorted order: the same options give the same
    ``plan.json`` whatever order they were given in."""
    if isinstance(value, dict):
        return {k: _key_sorted(value[k]) for k in sorted(value)}
    if isinstance(value, list):
        return [_key_sorted(v) for v in value]
    return value


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None
