"""Scenarios: a frozen, validated description of one inspection problem.

A scenario file (``scenarios/NAME.yaml``) has the sections below; every key is
optional except ``map`` and unknown keys are errors (with a did-you-mean hint).  A file
may start from another with ``base: other.yaml`` (a path relative to the file, or a
scenario name) and override only what differs; mappings merge deeply, except that a
map source (``ros`` / ``ascii`` / ``random``) the file names replaces the inherited one.  The ``name`` is
not inherited: without its own, a file is named after itself (``indoor-r8.yaml`` is
``indoor-r8``), since results and trial seeds are labelled by it.

.. code-block:: yaml

    name: indoor
    description: one line for `gasbench scenarios`
    map:                      # exactly one of ros / ascii / random
      ros: maps/indoor.yaml   #   ROS map_server yaml, relative to this file
      ascii: |                #   '#' occupied, '.' free, '?' unknown
      random: {n: 26, obstacle_fraction: 0.1, seed: 0}
      cell_size_m: 0.5        # planning cell size [m] (the map is resampled)
      unknown_blocks_beam: true
      obstacle_height_m: 2.5  # height of walls/trees in the simulation [m]
      pipes: maps/pipes.yaml  # optional pipe runs (world polylines) for source placement
    sensing: {headings: 4, radius_m: 10, fov_deg: 90, sweep_step_deg: 1, ...}
    motion: {move_time_s: 1.0, rotate_time_s: 2.0, start: null}
    gas: {...}                # sources and wind, see GasSpec
    sensor: {...}             # TDLAS, see SensorSpec
    trials: {count: 10, seed: 0}

Names ``random-N`` and ``random-N-sS`` (N cells a side, map seed S) are generated
scenarios based on ``scenarios/random.yaml``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import re
import types
import typing
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from gasbench.errors import GasbenchError, did_you_mean, file_not_found, is_finite_number, read_text, read_yaml

if TYPE_CHECKING:  # annotations only: the grid module (numpy, scipy) loads when a grid is made
    import numpy as np

    from gasbench.grid import OccupancyGrid

__all__ = [
    "SCENARIO_DIR",
    "GasSpec",
    "MapSpec",
    "MotionSpec",
    "Scenario",
    "SensingSpec",
    "SensorSpec",
    "SourceSpec",
    "TrialsSpec",
    "WindSpec",
    "apply_overrides",
    "list_scenarios",
    "load_scenario",
    "scenario_from_dict",
]

def _scenario_dir() -> Path:
    """``$GASBENCH_SCENARIOS``, else the copy installed with the package (a wheel), else the
    repository's ``scenarios/`` (a source checkout, which has no ``gasbench/_scenarios``),
    else ``./scenarios``.  The installed copy comes first, so a stray ``scenarios/``
    folder beside site-packages is never taken for ours."""
    from gasbench.resources import shipped_dir

    env = os.environ.get("GASBENCH_SCENARIOS")
    if env:
        return Path(env)
    shipped = shipped_dir("scenarios")
    return shipped if shipped.is_dir() else Path.cwd() / "scenarios"


SCENARIO_DIR = _scenario_dir()
PLACEMENTS = ("near_walls", "uniform")
#: The ``map`` keys that name files, relative to the scenario file that names them.
MAP_FILES = ("ros", "pipes")


# -- spec dataclasses -----------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class RandomMapSpec:
    """The paper's random maps (§V-A)."""

    n: int = 26                      # cells a side
    obstacle_fraction: float = 0.1   # fraction of occupied cells
    seed: int = 0                    # map seed
    connected: bool = True           # redraw until the free cells are connected


@dataclasses.dataclass(frozen=True)
class MapSpec:
    """Where the occupancy grid comes from and how it is resampled."""

    ros: str | None = None           # ROS map_server yaml (relative to the scenario file)
    ascii: str | None = None         # inline ASCII map
    random: RandomMapSpec | None = None
    cell_size_m: float = 0.5         # planning cell size [m]
    unknown_blocks_beam: bool = True  # unknown cells stop the beam (and the robot)
    obstacle_height_m: float = 2.5   # obstacle height in the simulation [m]
    pipes: str | None = None         # pipe runs yaml (relative to the scenario file)
    unreachable: str = "error"       # free cells the robot cannot reach: error | exclude


@dataclasses.dataclass(frozen=True)
class SensingSpec:
    """Sensing configurations (paper §III): Θ, r, φ, and the sweep."""

    headings: int = 4                # |Θ|, evenly spaced from east, counter-clockwise
    radius_m: float = 10.0           # sensing radius r [m]
    fov_deg: float = 90.0            # sector angle φ [deg]
    sweep_step_deg: float = 1.0      # pan step of the sweep [deg]
    pan_rate_deg_s: float = 10.0     # pan speed while sweeping [deg/s]
    sensing_time_s: float | None = None  # t_s per configuration [s]; default fov / pan rate
    sensor_height_m: float = 1.0     # beam origin above ground [m]
    ground_ranges_m: tuple[float, ...] | None = None  # raster rows: where each row's beams meet the floor [m]
    aim_height_m: float | None = None  # beams that meet a wall within range meet it at this height [m]
    min_range_m: float = 0.0         # blind zone [m]: nearer cell centres are not seen (0 = paper)

    @property
    def fov(self) -> float:
        """φ [rad]."""
        return math.radians(self.fov_deg)

    @property
    def sensing_time(self) -> float:
        """t_s [s]: the explicit value, else the time to pan through φ once per raster row."""
        if self.sensing_time_s is not None:
            return self.sensing_time_s
        rows = len(self.ground_ranges_m) if self.ground_ranges_m else 1
        return rows * self.fov_deg / self.pan_rate_deg_s


@dataclasses.dataclass(frozen=True)
class MotionSpec:
    """Pose-graph costs (paper Fig. 3) and the start pose."""

    move_time_s: float = 1.0         # t_c: one cell forward [s]
    rotate_time_s: float = 2.0       # t_r: one heading step (2π/|Θ|) [s]
    # (x [m], y [m], yaw [deg], a multiple of 360 / sensing.headings); None = first free cell, east
    start: tuple[float, float, float] | None = None


@dataclasses.dataclass(frozen=True)
class SourceSpec:
    """Randomised leak sources (paper §VI)."""

    count: int = 4
    placement: str = "near_walls"    # near_walls | uniform
    pipes_only: bool = False         # near_walls: only cells along map.pipes (ignored by uniform)
    min_spacing_m: float = 3.0       # minimum distance between sources [m]
    height_m: float = 0.5            # release height [m]
    rate_g_s: tuple[float, float] = (0.1, 0.5)  # emission rate range [g/s]: a ~1 mm hole in a 1-3 bar(g) line


@dataclasses.dataclass(frozen=True)
class WindSpec:
    """Per-trial wind: speed and direction drawn uniformly from ranges."""

    speed_m_s: tuple[float, float] = (0.2, 1.0)        # [m/s]
    direction_deg: tuple[float, float] = (0.0, 360.0)  # blowing towards, CCW from east [deg]
    stability: tuple[str, ...] = ("D",)                # Pasquill-Gifford classes to draw from


@dataclasses.dataclass(frozen=True)
class GasSpec:
    """Methane release and dispersion."""

    sources: SourceSpec = SourceSpec()
    wind: WindSpec = WindSpec()
    min_wind_m_s: float = 0.1        # floor on wind speed in the plume model [m/s]
    sigma0_m: float = 0.1            # initial plume spread at the source [m]
    virtual_source: bool = True      # Turner's virtual point source for sigma0 (see gas.PlumeField)
    line_of_sight: bool = True       # zero concentration behind walls (indoor)
    reflect_walls: bool | None = None  # a leak's own wall turns the wind and reflects the gas (null: = line_of_sight)
    sigma_v_m_s: float = 0.0         # lateral turbulence for AERMOD plume meander [m/s]; 0 = off

    @property
    def walls_reflect(self) -> bool:
        """Whether a leak's own wall turns the wind and reflects the gas: ``reflect_walls``,
        or, unset, ``line_of_sight`` (walls reflect wherever they stop the gas)."""
        return self.line_of_sight if self.reflect_walls is None else self.reflect_walls


@dataclasses.dataclass(frozen=True)
class SensorSpec:
    """TDLAS instrument (paper §VI: background ≈100 ppm·m, threshold 1000 ppm·m)."""

    background_ppm_m: float = 100.0
    noise_std_ppm_m: float = 20.0
    threshold_ppm_m: float = 1000.0
    max_range_m: float = 30.0


@dataclasses.dataclass(frozen=True)
class TrialsSpec:
    count: int = 10
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One inspection problem, resolved and validated."""

    map: MapSpec
    name: str = "unnamed"
    description: str = ""
    sensing: SensingSpec = SensingSpec()
    motion: MotionSpec = MotionSpec()
    gas: GasSpec = GasSpec()
    sensor: SensorSpec = SensorSpec()
    trials: TrialsSpec = TrialsSpec()
    # the file it was loaded from ("" if built in code); set by the loader, never by the file
    path: str = dataclasses.field(default="", metadata={"in_files": False})

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (YAML/JSON ready: tuples as lists), ``path`` included.  Map
        files (``map.ros``, ``map.pipes``) are as the scenario holds them: absolute when
        it was loaded from a file (the loader resolves them), else as given; resolve one
        with :meth:`resolve`."""
        return _plain(dataclasses.asdict(self))

    def resolve(self, relative: str | None) -> Path | None:
        """A path from the scenario file's folder."""
        if relative is None:
            return None
        p = Path(relative)
        if not p.is_absolute():
            p = (Path(self.path).parent if self.path else Path.cwd()) / p
        return p

    def load_grid(self, whole: bool = False) -> OccupancyGrid:
        """The planning grid this scenario describes.

        Free cells the robot cannot reach from the start (or, without a start, from the
        largest free region) are an error, or with ``map.unreachable: exclude`` marked
        unknown with a warning.  ``whole``: the map as it is, reachable or not (for
        ``gasbench inspect``, which reports them)."""
        from gasbench.grid import from_ascii, load_ros_map, random_map

        m = self.map
        where = f"{m.ros}" if m.ros is not None else f"{self.path or self.name}: map"
        if m.ros is not None:  # load_ros_map's messages name the map file
            ros = self.resolve(m.ros)
            if not ros.exists():
                raise file_not_found(ros, "map.ros", where=self.path or self.name)
            grid = load_ros_map(ros, cell_size=m.cell_size_m)
        else:
            source = "ascii" if m.ascii is not None else "random"
            try:
                if m.ascii is not None:
                    grid = from_ascii(m.ascii, cell_size=m.cell_size_m)
                else:
                    r = m.random
                    grid = random_map(r.n, r.obstacle_fraction, r.seed, m.cell_size_m, r.connected)
            except GasbenchError as exc:  # name the file and the key the map came from
                raise GasbenchError(f"{self.path or self.name}: map.{source}: {exc}") from None
        if grid.n_free == 0:
            raise GasbenchError(f"{where}: the map has no free cell at {m.cell_size_m} m cells")
        return grid if whole else self._reachable_part(grid, where)

    def start_cell(self, grid) -> tuple[int, int] | None:
        """The grid cell of ``motion.start`` (None if no start is given)."""
        import numpy as np

        if self.motion.start is None:
            return None
        x, y, _ = self.motion.start
        r, c = grid.world_to_cell(x, y)
        where = f"{self.path or self.name}: motion.start = ({x}, {y})"
        if not grid.contains(r, c):
            raise GasbenchError(f"{where} is off the map, which spans {grid.span_text()}")
        if not grid.free[r, c]:
            what = "occupied" if grid.occupied[r, c] else "unknown"
            free = grid.free_cells()
            fx, fy = grid.cell_to_world(free[:, 0], free[:, 1])
            k = int(np.argmin(np.hypot(fx - x, fy - y))) if len(free) else None
            near = f"; the nearest free cell centre is ({fx[k]:g}, {fy[k]:g})" if k is not None else ""
            raise GasbenchError(f"{where} is in cell (row {int(r)}, col {int(c)}), which is {what}{near}")
        return int(r), int(c)

    def unreachable_cells(self, grid: OccupancyGrid) -> tuple[np.ndarray, int, str]:
        """The free cells of ``grid`` outside the robot's 4-connected free region: the
        start's, or without a start the largest.  Returns the mask, the number of free
        regions and what the robot starts from ("the start" or "the largest free region")."""
        import numpy as np

        labels, n = grid.free_components()
        if n <= 1:  # all reachable, wherever the start is (load_grid does not check it)
            return np.zeros(grid.shape, dtype=bool), n, "the start"
        start = self.start_cell(grid)
        what = "the start" if start is not None else "the largest free region"
        sizes = np.bincount(labels.ravel())[1:]
        keep = labels[start] if start is not None else int(np.argmax(sizes)) + 1
        return grid.free & (labels != keep), n, what

    def planning_grid(self, grid: OccupancyGrid, cut: np.ndarray | None = None) -> OccupancyGrid:
        """``grid`` (the whole map, ``load_grid(whole=True)``) as planning sees it: with
        ``map.unreachable: exclude`` its unreachable free cells marked unknown (no warning),
        else as it is (planning refuses unreachable cells, see :meth:`load_grid`).
        ``cut``: those cells, if :meth:`unreachable_cells` already found them."""
        if self.map.unreachable != "exclude":
            return grid
        if cut is None:
            cut = self.unreachable_cells(grid)[0]
        return grid.with_layers(unknown=grid.unknown | cut) if cut.any() else grid

    def _reachable_part(self, grid, where: str):
        """Check that every free cell is reachable; drop the rest if the scenario says so."""
        import warnings

        import numpy as np

        cut, n, what = self.unreachable_cells(grid)
        if n <= 1:
            return grid
        r, c = np.argwhere(cut)[0]
        if self.map.unreachable == "error":
            raise GasbenchError(
                f"{where}: {int(cut.sum())} free cell(s) in {n - 1} region(s) cannot be reached from {what}, "
                f"e.g. (row {r}, col {c}); set map.unreachable: exclude (or pass --exclude-unreachable) "
                "to leave them out of the plan"
            )
        warnings.warn(
            f"{where}: excluding {int(cut.sum())} unreachable free cell(s) in {n - 1} region(s) "
            f"(not reachable from {what}), e.g. (row {r}, col {c})",
            stacklevel=2,
        )
        return self.planning_grid(grid, cut)

    def load_pipes(self) -> list[list[tuple[float, float]]]:
        """Pipe runs as world polylines [m] (empty if the scenario has none)."""
        path = self.resolve(self.map.pipes)
        if path is None:
            return []
        if not path.exists():
            raise file_not_found(path, "map.pipes", where=self.path or self.name)
        data = read_yaml(path, "map.pipes file") or {}
        pipes = data.get("pipes") if isinstance(data, dict) else None
        if not isinstance(pipes, list):
            raise GasbenchError(f"{path}: expected a key 'pipes' holding a list of polylines")
        try:
            runs = [[(float(x), float(y)) for x, y in run] for run in pipes]
        except (TypeError, ValueError):
            raise GasbenchError(f"{path}: each pipe must be a list of [x, y] points") from None
        for i, run in enumerate(runs):
            if len(run) < 2:
                raise GasbenchError(f"{path}: pipes[{i}] has {len(run)} point(s); a pipe run is a polyline of "
                                    "at least 2 [x, y] points [m]")
            for x, y in run:
                if not (math.isfinite(x) and math.isfinite(y)):
                    raise GasbenchError(f"{path}: pipes[{i}] has the point [{x}, {y}]; points must be finite [m]")
        return runs

    def geometry(self, cell_size: float | None = None):
        """The :class:`~gasbench.candidates.SensorGeometry` in grid units."""
        from gasbench.candidates import SensorGeometry

        s = cell_size or self.map.cell_size_m
        return SensorGeometry(
            n_headings=self.sensing.headings,
            radius_cells=self.sensing.radius_m / s,
            fov=self.sensing.fov,
            unknown_blocks=self.map.unknown_blocks_beam,
            min_range_cells=self.sensing.min_range_m / s,
        )


def _plain(obj: Any) -> Any:
    """``obj`` with every tuple, nested in dicts and lists, as a list."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


# -- validation -----------------------------------------------------------------------

#: The lowest beam origin above the floor [m]: the pan-tilt unit directly on the Husky's
#: top plate, no mast (0.5563 m from the URDFs; ``tests/test_sim_world.py`` checks it
#: against :class:`gasbench.sim.robot.Robot`, which reads them).
LOWEST_SENSOR_HEIGHT_M = 0.557


def _fail(where: str, key: str, value: Any, allowed: str) -> GasbenchError:
    return GasbenchError(f"{where}: {key} = {value!r} is not allowed; expected {allowed}")


def _convert(tp: Any, value: Any, where: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        non_none = [a for a in args if a is not type(None)]
        errors = []
        for a in non_none:
            try:
                return _convert(a, value, where, key)
            except GasbenchError as exc:
                errors.append(exc)
        raise errors[0]
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise _fail(where, key, value, f"a mapping of {sorted(f.name for f in dataclasses.fields(tp))}")
        return _build(tp, value, where, f"{key}.")
    if origin is tuple:
        if isinstance(value, (int, float, str)) and len(args) == 2 and args[1] is Ellipsis:
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise _fail(where, key, value, "a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, where, key) for v in value)
        if len(value) != len(args):
            raise _fail(where, key, value, f"a list of {len(args)} values")
        return tuple(_convert(a, v, where, key) for a, v in zip(args, value, strict=True))
    if tp is bool:
        if not isinstance(value, bool):
            raise _fail(where, key, value, "true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(where, key, value, "a whole number")
        return value
    if tp is float:
        if not (isinstance(value, (int, float)) and is_finite_number(value)):  # bools are not numbers
            if isinstance(value, str) and re.fullmatch(r"[+-]?\d+(\.\d*)?[eE][+-]?\d+", value.strip()):
                # YAML 1.1 reads 1e6 as text: it wants a dot and a signed exponent
                raise _fail(where, key, value, f"a number (write {float(value):.1e} in YAML)")
            raise _fail(where, key, value, "a number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise _fail(where, key, value, "a string")
        return value
    raise TypeError(f"unsupported field type {tp}")  # pragma: no cover - programming error


def _build(cls: type, data: dict, where: str, prefix: str = "") -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    kwargs = {}
    for key, value in data.items():
        if key not in names:
            raise _unknown_key(where, prefix, key, names)
        kwargs[key] = _convert(hints[key], value, where, f"{prefix}{key}")
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise GasbenchError(f"{where}: {prefix.rstrip('.') or 'scenario'}: {exc}") from None


def _positive(where: str, key: str, value: float, strict: bool = True) -> None:
    if value is None:
        return
    if (strict and not value > 0) or (not strict and value < 0):
        raise _fail(where, key, value, "a number > 0" if strict else "a number >= 0")


#: What a scenario name may be: it names run folders and seeds the trials.
NAME_RULE = "a non-empty name without path separators (/, \\, :), leading dot or surrounding spaces"


def valid_name(name: str) -> bool:
    """Whether ``name`` follows :data:`NAME_RULE`."""
    return bool(name.strip()) and name == name.strip() and not name.startswith(".") and not any(
        ch in name for ch in "/\\:") and name.isprintable()


def _validate(s: Scenario, where: str) -> None:
    """Check a built scenario's values, section by section; the first bad one is a
    :class:`GasbenchError` naming ``where``, the dotted key and what is allowed."""
    if not valid_name(s.name):
        raise _fail(where, "name", s.name, f"{NAME_RULE}; it names run folders and seeds the trials")
    _validate_map(s, where)
    _validate_sensing(s, where)
    _validate_motion(s, where)
    _validate_gas(s, where)
    _validate_sensor(s, where)
    _validate_trials(s, where)


def _validate_map(s: Scenario, where: str) -> None:
    """``map``: exactly one source, the cell size, the random map's parameters."""
    m = s.map
    given = [k for k in MAP_SOURCES if getattr(m, k) is not None]
    if len(given) != 1:
        raise GasbenchError(f"{where}: map needs exactly one of ros, ascii, random (got {given or 'none'})")
    _positive(where, "map.cell_size_m", m.cell_size_m)
    if m.unreachable not in ("error", "exclude"):
        raise _fail(where, "map.unreachable", m.unreachable, "'error' or 'exclude'")
    _positive(where, "map.obstacle_height_m", m.obstacle_height_m)
    if m.random is not None:
        if m.random.n < 1:
            raise _fail(where, "map.random.n", m.random.n, "a whole number >= 1")
        if not 0 <= m.random.obstacle_fraction < 1:
            raise _fail(where, "map.random.obstacle_fraction", m.random.obstacle_fraction, "a number in [0, 1)")
        if m.random.seed < 0:
            raise _fail(where, "map.random.seed", m.random.seed, "a whole number >= 0")


def _validate_sensing(s: Scenario, where: str) -> None:
    """``sensing``: Θ, r, φ, the sweep, and the heights and ranges the pan-tilt unit can reach."""
    m = s.map
    se = s.sensing
    if se.headings < 4 or se.headings % 4:
        raise _fail(where, "sensing.headings", se.headings,
                    "a multiple of 4 (4 or 8 in the paper): the robot drives forward along its heading, so "
                    "it needs the four grid directions among the headings to reach every cell")
    _positive(where, "sensing.radius_m", se.radius_m)
    if not 0 < se.fov_deg <= 360:
        raise _fail(where, "sensing.fov_deg", se.fov_deg, "an angle in (0, 360] degrees")
    _positive(where, "sensing.sweep_step_deg", se.sweep_step_deg)
    if se.sweep_step_deg > se.fov_deg:
        raise _fail(where, "sensing.sweep_step_deg", se.sweep_step_deg,
                    f"at most sensing.fov_deg = {se.fov_deg} deg (a coarser step casts only the sector's two "
                    "edge beams)")
    _positive(where, "sensing.pan_rate_deg_s", se.pan_rate_deg_s)
    _positive(where, "sensing.sensing_time_s", se.sensing_time_s, strict=False)
    _positive(where, "sensing.sensor_height_m", se.sensor_height_m)
    if se.sensor_height_m < LOWEST_SENSOR_HEIGHT_M:
        raise _fail(where, "sensing.sensor_height_m", se.sensor_height_m,
                    f"at least {LOWEST_SENSOR_HEIGHT_M} m, the beam origin with the pan-tilt unit directly on "
                    "the Husky's top plate")
    if se.sensor_height_m >= m.obstacle_height_m:
        raise _fail(where, "sensing.sensor_height_m", se.sensor_height_m,
                    f"a height below map.obstacle_height_m = {m.obstacle_height_m} m (the planner takes walls "
                    "as opaque; a beam from above them would see over them)")
    _positive(where, "sensing.aim_height_m", se.aim_height_m, strict=False)
    if se.aim_height_m is not None and se.aim_height_m >= m.obstacle_height_m:
        raise _fail(where, "sensing.aim_height_m", se.aim_height_m,
                    f"a height below map.obstacle_height_m = {m.obstacle_height_m} m (a beam aimed higher "
                    "passes over the wall it was aimed at)")
    if not 0 <= se.min_range_m < se.radius_m:
        raise _fail(where, "sensing.min_range_m", se.min_range_m, f"a number >= 0 and below radius_m = {se.radius_m}")
    for g in se.ground_ranges_m or ():
        if not 0 < g <= se.radius_m:
            raise _fail(where, "sensing.ground_ranges_m", g, f"distances in (0, radius_m = {se.radius_m}] m")
    # A sweep aims its beams at the ground at these ranges; the pan-tilt unit tilts down at
    # most its URDF limit, so nearer than sensor_height / tan(limit) is out of reach.
    from gasbench.resources import joint_limits

    steepest = joint_limits("tilt_joint")[1]
    nearest = se.sensor_height_m / math.tan(steepest)
    for key, g in [("sensing.radius_m", se.radius_m)] + [("sensing.ground_ranges_m", g)
                                                         for g in se.ground_ranges_m or ()]:
        if g < nearest:
            raise _fail(where, key, g, f"a range >= {nearest:.3f} m: from sensing.sensor_height_m = "
                        f"{se.sensor_height_m} m the beam meets the ground no nearer within the pan-tilt unit's "
                        f"tilt limit of {math.degrees(steepest):.0f} deg")


def _validate_motion(s: Scenario, where: str) -> None:
    """``motion``: the step costs, and a start yaw on one of the headings."""
    se = s.sensing
    _positive(where, "motion.move_time_s", s.motion.move_time_s)
    _positive(where, "motion.rotate_time_s", s.motion.rotate_time_s, strict=False)
    if s.motion.start is not None:
        step = 360.0 / se.headings
        yaw = s.motion.start[2]
        if abs(yaw / step - round(yaw / step)) > 1e-9:
            raise _fail(where, "motion.start", list(s.motion.start),
                        f"[x, y, yaw] with yaw one of the {se.headings} headings (a multiple of {step:g} deg)")


def _validate_gas(s: Scenario, where: str) -> None:
    """``gas``: the leaks, the wind ranges and classes, and the plume model's parameters."""
    from gasbench.gas import STABILITY_CLASSES, virtual_source_distances

    m = s.map
    g = s.gas
    src = g.sources
    if src.count < 1:
        raise _fail(where, "gas.sources.count", src.count, "a whole number >= 1")
    if src.placement not in PLACEMENTS:
        raise GasbenchError(
            f"{where}: gas.sources.placement = {src.placement!r}{did_you_mean(src.placement, PLACEMENTS)}; "
            f"allowed: {', '.join(PLACEMENTS)}"
        )
    _positive(where, "gas.sources.min_spacing_m", src.min_spacing_m, strict=False)
    _positive(where, "gas.sources.height_m", src.height_m, strict=False)
    if src.height_m >= m.obstacle_height_m:
        raise _fail(where, "gas.sources.height_m", src.height_m,
                    f"a height below map.obstacle_height_m = {m.obstacle_height_m} m (leaks are on the walls' "
                    "pipework, and the walls stop the gas)")
    if src.pipes_only and src.placement == "near_walls" and m.pipes is None:
        raise _fail(where, "gas.sources.pipes_only", True, "false, unless map.pipes names the pipe runs yaml "
                    "(a map that replaces its base's map leaves the base's pipes behind)")
    lo, hi = src.rate_g_s
    if not 0 < lo <= hi:
        raise _fail(where, "gas.sources.rate_g_s", list(src.rate_g_s), "[low, high] with 0 < low <= high")
    lo, hi = g.wind.speed_m_s
    if not 0 <= lo <= hi:
        raise _fail(where, "gas.wind.speed_m_s", list(g.wind.speed_m_s), "[low, high] with 0 <= low <= high")
    lo, hi = g.wind.direction_deg
    if not lo <= hi:
        raise _fail(where, "gas.wind.direction_deg", list(g.wind.direction_deg), "[low, high] with low <= high")
    for cls in g.wind.stability:
        if cls not in STABILITY_CLASSES:
            raise _fail(where, "gas.wind.stability", cls, f"classes from {', '.join(STABILITY_CLASSES)}")
    if not g.wind.stability:
        raise _fail(where, "gas.wind.stability", [], "at least one class")
    _positive(where, "gas.min_wind_m_s", g.min_wind_m_s)
    _positive(where, "gas.sigma0_m", g.sigma0_m)
    if g.virtual_source:  # the Briggs spreads must reach sigma0 somewhere downwind
        for cls in g.wind.stability:
            try:
                virtual_source_distances(g.sigma0_m, cls)
            except GasbenchError as exc:
                raise _fail(where, "gas.sigma0_m", g.sigma0_m, f"a spread every class of gas.wind.stability "
                            f"reaches, for its virtual point source ({exc})") from None
    _positive(where, "gas.sigma_v_m_s", g.sigma_v_m_s, strict=False)
    if g.reflect_walls and not g.line_of_sight:
        raise _fail(where, "gas.reflect_walls", True, "false (or unset) with gas.line_of_sight: false, "
                    "since walls reflect gas only where they stop it")


def _validate_sensor(s: Scenario, where: str) -> None:
    """``sensor``: background, noise, a threshold above the background, a range no shorter than
    ``sensing.radius_m``."""
    se = s.sensing
    so = s.sensor
    _positive(where, "sensor.background_ppm_m", so.background_ppm_m, strict=False)
    _positive(where, "sensor.noise_std_ppm_m", so.noise_std_ppm_m, strict=False)
    _positive(where, "sensor.threshold_ppm_m", so.threshold_ppm_m)
    if so.threshold_ppm_m <= so.background_ppm_m:
        raise _fail(where, "sensor.threshold_ppm_m", so.threshold_ppm_m,
                    f"a reading above sensor.background_ppm_m = {so.background_ppm_m} ppm·m (else every beam "
                    "reads positive)")
    _positive(where, "sensor.max_range_m", so.max_range_m)
    if so.max_range_m is not None and se.radius_m is not None and se.radius_m > so.max_range_m:
        raise _fail(where, "sensing.radius_m", se.radius_m,
                    f"at most sensor.max_range_m = {so.max_range_m} m (the instrument's longest usable beam)")


def _validate_trials(s: Scenario, where: str) -> None:
    """``trials``: count and first seed."""
    if s.trials.count < 1:
        raise _fail(where, "trials.count", s.trials.count, "a whole number >= 1")
    if s.trials.seed < 0:
        raise _fail(where, "trials.seed", s.trials.seed, "a whole number >= 0")


# -- loading --------------------------------------------------------------------------

def _merge(base: dict, delta: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in delta.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


MAP_SOURCES = ("ros", "ascii", "random")


def _other_sources_dropped(base: dict, delta: dict) -> dict:
    """``base`` without the map sources that ``delta`` replaces: a derived file or an
    override that names a map source (``map.ros``, ``map.ascii``, ``map.random``) swaps
    the inherited one out, rather than adding a second source to it.  The inherited pipe
    runs go with a replaced map (they are drawn on it), unless ``delta`` names them."""
    base_map, delta_map = base.get("map"), delta.get("map")
    if not (isinstance(base_map, dict) and isinstance(delta_map, dict)):
        return base
    named = {k: delta_map[k] for k in MAP_SOURCES if delta_map.get(k) is not None}
    if not named:
        return base
    gone = set(MAP_SOURCES) - set(named)

    def same(key: str, value: Any) -> bool:  # a ROS map is a file, however its path is spelt
        old = base_map.get(key)
        if key == "ros" and isinstance(old, str) and isinstance(value, str):
            return Path(old).resolve() == Path(value).resolve()
        return old == value

    # another map: another source, or another file or text (a mapping merges into a random map)
    if any(base_map.get(k) is not None for k in gone) or any(
            not isinstance(v, dict) and not same(k, v) for k, v in named.items()):
        gone.add("pipes")
    return {**base, "map": {k: v for k, v in base_map.items() if k not in gone}}


def _read_yaml(path: Path) -> dict:
    """A scenario file's mapping; read_yaml names the file if it is missing ("scenario file:
    file not found: PATH"), a folder, unreadable, not UTF-8 or malformed."""
    data = read_yaml(path, "scenario file")
    if not isinstance(data, dict):
        raise GasbenchError(f"{path}: a scenario must be a mapping of sections (map, sensing, ...)")
    return data


def _unknown_key(where: str, prefix: str, key: str, names: list[str]) -> GasbenchError:
    return GasbenchError(f"{where}: unknown key '{prefix}{key}'{did_you_mean(key, names)}; allowed: {', '.join(names)}")


def _check_keys(cls: type, data: dict, where: str, prefix: str = "") -> None:
    """Unknown keys in ``data`` (one file, before merging) are errors naming that file."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.metadata.get("in_files", True)]
    for key, value in data.items():
        if key not in names:
            raise _unknown_key(where, prefix, key, names)
        tp = hints[key]
        if dataclasses.is_dataclass(tp) and isinstance(value, dict):
            _check_keys(tp, value, where, f"{prefix}{key}.")


def _resolve_file_dict(path: Path, seen: tuple[Path, ...] = (), bases: list[Path] | None = None) -> dict:
    """The file's dict with ``base`` chains merged and map paths made absolute; each
    file's keys are checked on their own, so an unknown key names its file.  ``bases``
    collects the base files read, nearest first."""
    path = path.resolve()
    if path in seen:
        raise GasbenchError(f"{path}: 'base' chain loops back to itself")
    data = _read_yaml(path)
    _check_keys(Scenario, {k: v for k, v in data.items() if k != "base"}, str(path))
    # make relative file references absolute so merges across folders stay correct
    m = data.get("map")
    if isinstance(m, dict):
        for key in MAP_FILES:
            if isinstance(m.get(key), str) and not Path(m[key]).is_absolute():
                m[key] = str((path.parent / m[key]).resolve())
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise _fail(str(path), "base", base, "a scenario name or a path to a scenario yaml")
    base_path = _find(base, relative_to=path.parent, where=path)
    if bases is not None:
        bases.append(base_path.resolve())
    inherited = _resolve_file_dict(base_path, (*seen, path), bases)
    inherited.pop("name", None)  # a derived scenario is not its base: its own name, else its file's
    return _merge(_other_sources_dropped(inherited, data), data)


_RANDOM_NAME = re.compile(r"^random-(\d+)(?:-s(\d+))?$")


def list_scenarios(directory: Path = SCENARIO_DIR) -> dict[str, str]:
    """Scenario names in the folder with their one-line descriptions."""
    out = {}
    for p in sorted(directory.glob("*.yaml")):
        try:
            data = yaml.safe_load(read_text(p, "scenario file")) or {}
        except (yaml.YAMLError, GasbenchError):  # a broken file is no scenario; loading it says why
            data = {}
        if isinstance(data, dict) and ("map" in data or "base" in data):
            out[p.stem] = str(data.get("description", "")).strip().splitlines()[0] if data.get("description") else ""
    return out


def _find(name: str, relative_to: Path | None = None, where: Path | None = None) -> Path:
    """The scenario file of a name or path; ``where``: the scenario whose ``base`` it is."""
    p = Path(name)
    if p.suffix in (".yaml", ".yml"):
        cand = p if p.is_absolute() or relative_to is None else relative_to / p
        if cand.exists():
            return cand
        if p.exists():
            return p
        if where is not None:
            raise file_not_found(cand, "base", where=where, value=name)
        raise file_not_found(cand, "scenario file")
    cand = SCENARIO_DIR / f"{name}.yaml"
    if cand.exists():
        return cand
    names = list(list_scenarios())
    raise GasbenchError(
        f"unknown scenario '{name}'{did_you_mean(name, [*names, 'random-26'])}; "
        f"known: {', '.join(names)}, random-N[-sSEED], or a path to a .yaml file"
    )


def scenario_from_dict(data: dict, where: str = "scenario", path: str = "") -> Scenario:
    """Build and validate a scenario from a plain dict (as read from YAML)."""
    data = dict(data)
    data.pop("base", None)
    scenario = _build(Scenario, data, where)
    if path:
        scenario = dataclasses.replace(scenario, path=path)
    _validate(scenario, where)
    return scenario


def set_dotted(data: dict, dotted: str, value: Any, where: str = "override") -> dict:
    """A copy of ``data`` with the value at ``a.b.c`` replaced (mappings created); a
    mapping given for a section merges into it, keeping the keys it does not name."""
    out = copy.deepcopy(data)
    node = out
    parts = dotted.split(".")
    for part in parts[:-1]:
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise GasbenchError(f"{where}: '{dotted}': '{part}' is not a section")
        node = nxt
    last = parts[-1]
    if isinstance(value, dict) and isinstance(node.get(last), dict):
        node[last] = _merge(node[last], value)  # a section given as a mapping merges, as base: does
    else:
        node[last] = value
    return out


def apply_overrides(scenario: Scenario, overrides: dict[str, Any], where: str = "override") -> Scenario:
    """A new scenario with dotted-path overrides (``{"sensing.radius_m": 15}``), validated."""
    data = scenario.to_dict()
    path = data.pop("path", "")
    delta: dict[str, Any] = {}  # all the overrides as one nested mapping, so their order does not matter
    for k, v in overrides.items():
        if k.split(".")[0] in ("base", "path"):
            raise GasbenchError(f"{where}: '{k}' cannot be overridden (the scenario is already resolved); "
                                "name the other scenario instead, or write a file with that base")
        nested = v
        for part in reversed(k.split(".")):
            nested = {part: nested}
        delta = _merge(delta, nested)
    data = _other_sources_dropped(data, delta)
    for k, v in overrides.items():
        data = set_dotted(data, k, v, where)
    return scenario_from_dict(data, where=where, path=path)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load ``scenarios/NAME.yaml``, a path, or a generated ``random-N[-sS]``."""
    name = str(name_or_path)
    match = _RANDOM_NAME.match(name)
    if match:
        n, seed = int(match.group(1)), int(match.group(2) or 0)
        if n < 1:
            raise GasbenchError(f"random scenario size must be >= 1, got '{name}'")
        path = SCENARIO_DIR / "random.yaml"
        data = _resolve_file_dict(path)
        data = set_dotted(data, "map.random", {**(data.get("map", {}).get("random") or {}), "n": n, "seed": seed})
        data["name"] = name
        return scenario_from_dict(data, where=f"{path} ({name})", path=str(path))
    path = _find(name)
    bases: list[Path] = []
    data = _resolve_file_dict(path, bases=bases)
    data.setdefault("name", path.stem)
    # value errors name the file and the bases its values may come from
    where = f"{path} (with base {', '.join(str(b) for b in bases)})" if bases else str(path)
    return scenario_from_dict(data, where=where, path=str(path))
