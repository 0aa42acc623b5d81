"""Plans: the ordered sensing configurations, the pose paths between them, the times.

A plan is what a robot executes: from its start pose it drives along the pose path to
configuration 1, sweeps it, drives on to configuration 2, ..., and returns to the start.
Mission time = travel time + Σ sensing time (paper §V).

JSON schema ``gasbench.plan/1`` (all angles in radians, positions in metres, world
frame of the planning grid)::

    {"schema": "gasbench.plan/1",
     "scenario": str, "planner": str, "tour_method": str,
     "grid": {"file": "grid.yaml" | null, "fingerprint": str, "shape": [rows, cols],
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
     "bounds": {"cover_lower_bound_s", "cover_objective_s", "cover_status", "tour_lower_bound_s",
                "tour_optimal"},
     "timings": {stage: seconds}}

Each ``path`` runs from the previous pose (the start, for step 1) to the step's pose,
both included.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from gasbench.candidates import Candidates
    from gasbench.grid import OccupancyGrid
    from gasbench.motion import PoseGraph
    from gasbench.planners.cover import Cover
    from gasbench.planners.tour import Tour

from gasbench.errors import GasbenchError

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
            "grid": self.grid, "sensing": self.sensing, "motion": self.motion, "start": self.start,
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
        if not isinstance(d, dict):
            raise GasbenchError(f"{where}: not a valid gasbench plan (a JSON object is needed, got "
                                f"{type(d).__name__})")
        if d.get("schema") != SCHEMA:
            raise GasbenchError(f"{where}: schema {d.get('schema')!r} is not {SCHEMA!r}")
        try:
            steps = tuple(
                Step(**{**s, "path": tuple(tuple(int(v) for v in p) for p in s["path"])}) for s in d["steps"]
            )
            return cls(
                scenario=d["scenario"], planner=d["planner"], tour_method=d["tour_method"], grid=d["grid"],
                sensing=d["sensing"], motion=d["motion"], start=d["start"], steps=steps,
                return_path=tuple(tuple(int(v) for v in p) for p in d["return_path"]),
                return_time_s=float(d["return_time_s"]), bounds=d["bounds"], timings=d["timings"],
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise GasbenchError(f"{where}: not a valid gasbench plan ({type(exc).__name__}: {exc})") from None

    @classmethod
    def load(cls, path: str | Path) -> Plan:
        path = Path(path)
        if not path.exists():
            raise GasbenchError(f"plan file not found: {path}")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise GasbenchError(f"{path}: not JSON ({exc})") from None
        return cls.from_dict(data, where=str(path))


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
) -> Plan:
    """Assemble a :class:`Plan` from the stages' outputs.

    Args:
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
        timings=dict(timings or {}),
    )


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None
