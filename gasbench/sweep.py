"""Parameter sweeps: spec → tasks → any ``concurrent.futures`` executor → SQLite ledger.

A **sweep spec** (YAML, ``experiments/*.yaml``) names base scenario(s), a parameter grid
over any scenario field by dotted path, planners, seeds and the task kind::

    name: fig7
    kind: plan                      # plan: cover + tour metrics; run: plan once + trials
    scenarios: [random]             # names (see `gasbench scenarios`) or .yaml paths
    overrides: {map.random.obstacle_fraction: 0.1}     # fixed for every task
    grid:                           # the Cartesian product of these axes ...
      map.random.n: [3, 5, 8]
      map.random.seed: {start: 0, stop: 9}             # inclusive range (step 1)
      sensing.radius_m: [15, 30]
    planners: [conv-spp, exact, greedy]
    planner_options:                # per planner (optional), as --planner-option gives them
      conv-spp: {max_iterations: 20, patience: 3}
      exact: {mip_gap: 0.01}
    tour: improved
    time_limit_s: 60                # exact solvers' time limit (part of the task)
    timeout_s: 900                  # per-task wall budget (status "timeout" beyond it)
    seeds: [0]                      # run only: the first trial seed of each task
    trials: 10                      # run only: trials per task (default: the scenario's)

``grid`` may also be a list of such mappings: the union of their products (one-at-a-time
sensitivity sweeps).  A block may name its own ``planners: [...]`` (instead of the
spec's), e.g. the exact ILP only on the map sizes where it can finish::

    grid:
      - {map.random.n: [3, 5, 40, 70], planners: [conv-spp, greedy]}
      - {map.random.n: [3, 5], planners: [exact]}

``planner_options`` maps planner names of the spec (or of its grid blocks) to their
options, checked when the spec is loaded (the file, the planner and the option are
named); every task of that planner runs with them.  A grid axis
``planner_options.PLANNER.KEY`` sweeps one option of one planner (a parameter study)::

    grid:
      map.random.n: [10, 20]
      planner_options.conv-spp.patience: [3, 5, 10]      # conv-spp x3; greedy runs once
    planners: [conv-spp, greedy]
    planner_options: {conv-spp: {max_iterations: 20}}   # merged into every conv-spp task

It multiplies only that planner's tasks; each carries the axis in its swept parameters
(the report's column of that name; empty for the other planners) and the spec's fixed
options merged with its value.  A key both fixed in ``planner_options`` and swept is
refused (``--grid`` on the command line replaces the fixed one instead).

A **task** is (kind, resolved scenario, swept parameters, planner, its options, tour,
time limit, seed, trials); its id is a content hash of exactly that, so the same
task gets the same id in every expansion, on every machine and executor.  A task
without planner options hashes as it did before they existed (its id is unchanged), and
different options give different ids, so a resumed sweep never counts a result of
other options as its own.

Execution: :func:`run_sweep` submits tasks to a local ``ProcessPoolExecutor`` or to
``distributed.Client(...).get_executor()`` through one code path, keeps a bounded
window of tasks in flight, and writes one row per finished task into
``DIR/results.sqlite`` (WAL; only the driver writes, one transaction per row).
Finished tasks are skipped on a rerun; a task that raises becomes an ``error`` row; a
worker that dies is retried once on a fresh pool and recorded as an error after that;
Ctrl-C leaves every committed row intact.  Tasks draw randomness only from their own
seed, so a task's metrics do not depend on the worker or the executor (wall-clock
timings are kept apart, in ``timings``).

Per-task timeout: enforced with ``SIGALRM`` when the task runs on a process's main
thread (local workers); Dask runs tasks on worker threads, where the budget is checked
after the task returns.  Either way a task over budget gets status ``timeout``.
Native solver calls (HiGHS) cannot be interrupted mid-call, so give the exact planner a
``time_limit_s`` as well.
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures as cf
import contextlib
import dataclasses
import decimal
import functools
import hashlib
import itertools
import json
import math
import os
import signal
import socket
import sqlite3
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from gasbench import package_versions
from gasbench.errors import (
    GasbenchError,
    check_time_limit,
    did_you_mean,
    file_not_found,
    float_text_hint,
    is_finite_number,
    json_value,
    load_yaml,
    read_yaml,
    writable_folder,
)
from gasbench.progress import Progress, hms
from gasbench.scenario import MAP_FILES, NAME_RULE, valid_name

__all__ = [
    "KINDS",
    "LEDGER_NAME",
    "STATUSES",
    "Ledger",
    "SweepSpec",
    "SweepSummary",
    "Task",
    "TaskTimeoutError",
    "expand",
    "load_spec",
    "local_executor",
    "register_cli",
    "run_sweep",
    "run_task",
    "spec_from_dict",
]

KINDS = ("plan", "run")
STATUSES = ("ok", "error", "timeout")  # a task row's status; SweepSummary counts each
LEDGER_NAME = "results.sqlite"
TASK_SCHEMA = 2                      # bump when a task's meaning changes (changes every id)
REPLICATE_KEYS = ("map.random.seed", "trials.seed")  # swept keys that are repetitions, not conditions
#: Scenario sections and keys a plan task's result does not depend on (they only drive
#: the simulation and the trials): left out of its id, so that a new leak, sensor or
#: simulation default does not run (and count) every plan again.
#: ``tests/test_sweep.py`` checks that changing each leaves the plan as it was.
PLAN_INDEPENDENT = ("description", "gas", "sensor", "trials", "map.obstacle_height_m", "map.pipes",
                    "sensing.sweep_step_deg", "sensing.sensor_height_m", "sensing.aim_height_m")
BLOCK_PLANNERS = "planners"           # a grid block's own planner list
OPTION_AXIS = "planner_options"      # grid key planner_options.PLANNER.KEY: one planner option swept
_SPEC_KEYS = ("name", "description", "kind", "scenarios", "overrides", "grid", "planners", "planner_options",
              "tour", "time_limit_s", "timeout_s", "seeds", "trials")


# -- spec -----------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring for the YAML)."""

    name: str
    kind: str
    scenarios: tuple[str, ...]
    grid: tuple[dict[str, tuple[Any, ...]], ...]
    planners: tuple[str, ...]
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    tour: str = "improved"
    time_limit_s: float | None = None
    timeout_s: float | None = None
    seeds: tuple[int, ...] = ()
    trials: int | None = None
    description: str = ""
    path: str = ""                   # the file it was loaded from ("" if built in code)
    planner_options: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)

    @property
    def swept_keys(self) -> list[str]:
        """Every dotted key some grid block sweeps, in first-seen order."""
        out: list[str] = []
        for block in self.grid:
            out += [k for k in block if k not in out and k != BLOCK_PLANNERS]
        return out

    def block_planners(self, block: Mapping[str, tuple[Any, ...]]) -> tuple[str, ...]:
        """The planners of a grid block: its own ``planners`` or the spec's."""
        return tuple(block.get(BLOCK_PLANNERS, self.planners))

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (YAML/JSON ready) that :func:`spec_from_dict` reads back."""
        d = dataclasses.asdict(self)
        d.pop("path")
        d["grid"] = [{k: list(v) for k, v in b.items()} for b in self.grid]
        for key in ("seeds", "trials", "time_limit_s", "timeout_s", "planner_options"):
            if d[key] in (None, [], (), {}):
                d.pop(key)
        return json.loads(json.dumps(d))


def _finite(v: Any) -> bool:
    """``v`` is an int or float (not a bool) that is finite as a float."""
    return isinstance(v, (int, float)) and is_finite_number(v)


def _non_finite(v: Any) -> Any:
    """The first non-finite float in ``v`` (a value, list or mapping, nested), else None."""
    if isinstance(v, float) and not math.isfinite(v):
        return v
    items = v.values() if isinstance(v, dict) else v if isinstance(v, (list, tuple)) else ()
    for x in items:
        bad = _non_finite(x)
        if bad is not None:
            return bad
    return None


#: Most values one ``{start, stop, step}`` grid range may expand to.
MAX_RANGE_VALUES = 100_000


def _decimals(v: float) -> int:
    """Decimal places of ``v`` as written (its shortest repr): 0.1 -> 1, 2.5e-3 -> 4."""
    exponent = decimal.Decimal(repr(float(v))).as_tuple().exponent
    return max(-int(exponent), 0)


def _values(where: str, key: str, raw: Any, finite: bool = True) -> tuple[Any, ...]:
    """A grid axis: a non-empty list, a scalar, or ``{start, stop[, step]}`` (stop inclusive);
    every number finite (unless not ``finite``: a planner option may be ``.inf``; a range's
    numbers always are)."""
    if isinstance(raw, dict):
        unknown = set(raw) - {"start", "stop", "step"}
        if unknown or "start" not in raw or "stop" not in raw:
            raise GasbenchError(f"{where}: grid '{key}': a range is {{start: A, stop: B, step: S}} "
                                f"(stop inclusive), got {raw!r}")
        start, stop, step = raw["start"], raw["stop"], raw.get("step", 1)
        nums = (start, stop, step)
        for name, v in zip(("start", "stop", "step"), nums, strict=True):
            if not _finite(v):
                raise GasbenchError(f"{where}: grid '{key}': range {name} = {v!r} is not allowed; start, stop "
                                    "and step must be finite numbers with step > 0")
        if step <= 0:
            raise GasbenchError(f"{where}: grid '{key}': range step = {step!r} is not allowed; start, stop "
                                "and step must be finite numbers with step > 0")
        n = math.floor((stop - start) / step + 1e-9) + 1
        if n < 1:
            raise GasbenchError(f"{where}: grid '{key}': empty range {raw!r}")
        if n > MAX_RANGE_VALUES:
            raise GasbenchError(f"{where}: grid '{key}': range {raw!r} has {n} values; at most "
                                f"{MAX_RANGE_VALUES} (a larger step, or split the sweep)")
        if all(isinstance(v, int) for v in nums):
            vals = [int(start + i * step) for i in range(n)]
        else:  # to the decimals of start and step: 1.0 + 7 * 0.1 is 1.7 (the id a list [1.7] gets)
            digits = max(_decimals(start), _decimals(step))
            vals = [round(start + i * step, digits) for i in range(n)]
        return tuple(vals)
    bad = _non_finite(raw) if finite else None
    if bad is not None:
        raise GasbenchError(f"{where}: grid '{key}' holds the value {bad!r}; values must be finite numbers")
    if isinstance(raw, list):
        if not raw:
            raise GasbenchError(f"{where}: grid '{key}' has no values")
        return tuple(raw)
    return (raw,)


def _planner_list(where: str, raw: Any) -> list[str]:
    from gasbench.planners.zoo import planner, planner_names

    planners = [raw] if isinstance(raw, str) else raw
    if not isinstance(planners, list) or not planners:
        raise GasbenchError(f"{where}: planners must be a non-empty list of {', '.join(planner_names())}")
    for p in planners:
        try:
            planner(str(p))  # a registered planner or a plug-in that imports
        except GasbenchError as exc:
            raise GasbenchError(f"{where}: {exc}") from None
    return planners


def _spec_planner_options(where: str, raw: Any, planners: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``planner_options``: planner name → its options, each a planner of the spec and checked."""
    from gasbench.planners.zoo import check_options

    if raw is None:
        return {}
    if not isinstance(raw, dict) or not all(isinstance(v, dict) for v in raw.values()):
        raise GasbenchError(f"{where}: planner_options must map planner names to their options, e.g. "
                            f"planner_options: {{conv-spp: {{max_iterations: 20}}}}; got {raw!r}")
    out = {}
    for name, opts in raw.items():
        if name not in planners:
            raise GasbenchError(f"{where}: planner_options: '{name}' is not a planner of this sweep"
                                f"{did_you_mean(str(name), planners)}; its planners: {', '.join(planners)}")
        try:
            out[name] = check_options(name, {k: json_value(v, str(k)) for k, v in opts.items()})
        except GasbenchError as exc:
            raise GasbenchError(f"{where}: planner_options.{name}: {exc}") from None
    return out


def _grid_blocks(where: str, raw: Any) -> tuple[dict[str, tuple[Any, ...]], ...]:
    if raw is None:
        return ({},)
    blocks = raw if isinstance(raw, list) else [raw]
    out = []
    for i, block in enumerate(blocks):
        if not isinstance(block, dict):
            raise GasbenchError(f"{where}: grid{f'[{i}]' if isinstance(raw, list) else ''} must map dotted "
                                f"scenario keys to value lists, e.g. {{sensing.radius_m: [5, 10]}}; got {block!r}")
        label = f"grid[{i}]" if isinstance(raw, list) else "grid"
        if "trials" in block:  # the report's 'trials' column is the trial count of a run task
            raise GasbenchError(f"{where}: {label}: sweep the trials by their keys, e.g. trials.seed: [0, 10], "
                                "not as a 'trials' mapping")
        out.append({str(k): (tuple(_planner_list(f"{where}: {label}", v)) if k == BLOCK_PLANNERS
                             else _values(where, str(k), v, finite=option_axis(str(k)) is None))
                    for k, v in block.items()})
    return tuple(out) or ({},)


def option_axis(key: str) -> tuple[str, str] | None:
    """``(planner, option)`` of a grid key ``planner_options.PLANNER.KEY``, else None (a
    scenario key).  A planner name may hold dots, an option name does not."""
    head, _, rest = key.partition(".")
    if head != OPTION_AXIS:
        return None
    planner, _, option = rest.rpartition(".")
    return planner, option


def _option_values(where: str, key: str, values: tuple[Any, ...], fixed: Mapping[str, Mapping[str, Any]],
                   planners: Sequence[str]) -> tuple[Any, ...]:
    """The values of the option axis ``key`` of a grid block (``where`` names the file and
    the block) as JSON values, each checked with the planner's fixed options."""
    from gasbench.planners.zoo import check_options

    planner, option = option_axis(key) or ("", "")
    if not planner or not option:
        raise GasbenchError(f"{where}: grid key '{key}': a planner option axis is "
                            f"{OPTION_AXIS}.PLANNER.KEY, e.g. {OPTION_AXIS}.conv-spp.patience")
    if planner not in planners:
        raise GasbenchError(f"{where}: '{key}': '{planner}' is not a planner of this grid block"
                            f"{did_you_mean(planner, planners)}; its planners: {', '.join(planners)}")
    own = fixed.get(planner, {})
    if option in own:
        raise GasbenchError(f"{where}: '{key}' is swept here and fixed in planner_options.{planner} "
                            f"({option}={own[option]!r}); keep one of them")
    out = []
    for v in values:
        value = json_value(v, f"{where}: '{key}'")
        try:
            check_options(planner, {**own, option: value})
        except GasbenchError as exc:
            raise GasbenchError(f"{where}: '{key}' = {v!r}: {exc}{float_text_hint(value)}") from None
        out.append(value)
    return tuple(out)


def _check_option_axes(where: str, raw_grid: Any, grid: tuple[dict[str, tuple[Any, ...]], ...],
                       planners: Sequence[str], fixed: Mapping[str, Mapping[str, Any]]
                       ) -> tuple[dict[str, tuple[Any, ...]], ...]:
    """``grid`` with the values of its planner option axes checked (see :func:`_option_values`)."""
    out = []
    for i, block in enumerate(grid):
        label = f"grid[{i}]" if isinstance(raw_grid, list) else "grid"
        mine = block.get(BLOCK_PLANNERS, planners)
        out.append({k: _option_values(f"{where}: {label}", k, v, fixed, mine) if option_axis(k) else v
                    for k, v in block.items()})
    return tuple(out)


def spec_from_dict(data: Mapping[str, Any], where: str = "sweep spec", path: str = "") -> SweepSpec:
    """Build and validate a spec from a plain dict (as read from YAML).

    Checks keys, kinds, planners, tour and the types of the numbers; the grid's scenario
    keys are checked when the spec is expanded (:func:`expand`), against the real
    scenario.
    """
    from gasbench.planners.tour import TOUR_METHODS

    if not isinstance(data, Mapping):
        raise GasbenchError(f"{where}: a sweep spec must be a mapping with keys {', '.join(_SPEC_KEYS)}")
    for key in data:
        if key not in _SPEC_KEYS:
            raise GasbenchError(f"{where}: unknown key '{key}'{did_you_mean(str(key), _SPEC_KEYS)}; "
                                f"allowed: {', '.join(_SPEC_KEYS)}")
    kind = data.get("kind")
    if kind not in KINDS:
        raise GasbenchError(f"{where}: kind = {kind!r}{did_you_mean(str(kind), KINDS)}; expected 'plan' "
                            "(cover + tour metrics) or 'run' (detection trials)")
    scenarios = data.get("scenarios")
    if isinstance(scenarios, str):
        scenarios = [scenarios]
    if not isinstance(scenarios, list) or not scenarios or not all(isinstance(s, str) for s in scenarios):
        raise GasbenchError(f"{where}: scenarios must be a non-empty list of scenario names or .yaml paths")
    planners = _planner_list(where, data.get("planners", ["conv-spp"]))
    tour = data.get("tour", "improved")
    if tour not in TOUR_METHODS:
        raise GasbenchError(f"{where}: tour = {tour!r}{did_you_mean(str(tour), TOUR_METHODS)}; "
                            f"allowed: {', '.join(TOUR_METHODS)}")
    overrides = data.get("overrides") or {}
    if not isinstance(overrides, dict):
        raise GasbenchError(f"{where}: overrides must map dotted scenario keys to values")

    def number(key: str) -> float | None:
        v = data.get(key)
        if v is None:
            return None
        if not _finite(v) or not v > 0:
            raise GasbenchError(f"{where}: {key} = {v!r} is not allowed; expected a finite number of seconds > 0")
        return float(v)

    seeds_raw = data.get("seeds")
    trials = data.get("trials")
    if kind == "plan":
        for key, val in (("seeds", seeds_raw), ("trials", trials)):
            if val is not None:
                raise GasbenchError(f"{where}: '{key}' is for kind 'run' (plans are deterministic); "
                                    "sweep map seeds through grid: map.random.seed")
        seeds: tuple[Any, ...] = ()
    else:
        seeds = _values(where, "seeds", seeds_raw) if seeds_raw is not None else ()
        if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
            raise GasbenchError(f"{where}: seeds must be whole numbers >= 0, got {list(seeds)}")
        if trials is not None and (isinstance(trials, bool) or not isinstance(trials, int) or trials < 1):
            raise GasbenchError(f"{where}: trials = {trials!r} is not allowed; expected a whole number >= 1")
    name = data.get("name") or (Path(path).stem if path else "sweep")
    if not isinstance(name, str) or not valid_name(name):  # it names the sweep's folder, as a scenario's does
        raise GasbenchError(f"{where}: name = {name!r} is not allowed; expected {NAME_RULE}")
    grid = _grid_blocks(where, data.get("grid"))
    every = list(dict.fromkeys([*planners, *(p for b in grid for p in b.get(BLOCK_PLANNERS, ()))]))
    options = _spec_planner_options(where, data.get("planner_options"), every)
    return SweepSpec(
        name=name, kind=kind, scenarios=tuple(scenarios),
        grid=_check_option_axes(where, data.get("grid"), grid, planners, options),
        planners=tuple(planners), overrides=dict(overrides), tour=tour, time_limit_s=number("time_limit_s"),
        timeout_s=number("timeout_s"), seeds=tuple(seeds), trials=trials,
        description=str(data.get("description") or "").strip(), path=path, planner_options=options,
    )


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec YAML."""
    p = Path(path)
    data = read_yaml(p, "sweep spec")  # names the file: missing, a folder, unreadable, not UTF-8, malformed
    return spec_from_dict(data, where=str(p), path=str(p.resolve()))


# -- tasks ----------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class Task:
    """One unit of work; plain data, picklable, the same on every executor.

    Attributes:
        id: content hash (16 hex digits) of everything that determines the result.
        params: the swept values of this task, by dotted key.
        scenario_dict: the resolved scenario (``Scenario.to_dict()``), rebuilt by the worker.
        seed, trials: run tasks: trials ``seed .. seed + trials - 1``.
        timeout_s: wall budget [s] (not part of the id).
        planner_options: the planner's keyword options (part of the id when any).
    """

    id: str
    sweep: str
    kind: str
    scenario: str
    params: dict[str, Any]
    planner: str
    tour: str
    time_limit_s: float | None
    seed: int
    trials: int
    scenario_dict: dict[str, Any]
    timeout_s: float | None = None
    planner_options: dict[str, Any] = dataclasses.field(default_factory=dict)


@functools.lru_cache(maxsize=256)
def _file_digest(path: str) -> str:
    """sha256 of a map file's bytes (a ROS map: its yaml and its image), "" if unreadable."""
    h = hashlib.sha256()
    try:
        p = Path(path)
        data = p.read_bytes()
        h.update(data)
        if p.suffix.lower() in (".yaml", ".yml"):
            meta = yaml.safe_load(data)
            if isinstance(meta, dict) and isinstance(meta.get("image"), str):
                h.update((p.parent / meta["image"]).read_bytes())
    except (OSError, yaml.YAMLError):
        return ""  # the task reports the missing file when it runs
    return h.hexdigest()[:16]


def _identity(scenario_dict: dict[str, Any], kind: str) -> dict[str, Any]:
    """The scenario as hashed: no file location; map files by name and content, so the
    id is the same on every machine and two different maps of one name differ; for plan
    tasks only what a plan depends on (not :data:`PLAN_INDEPENDENT`)."""
    d = json.loads(json.dumps(scenario_dict))
    where = d.pop("path", None)
    d.pop("description", None)
    if kind == "plan":
        for key in PLAN_INDEPENDENT:
            section, _, name = key.partition(".")
            if not name:
                d.pop(section, None)
            elif isinstance(d.get(section), dict):
                d[section].pop(name, None)
    m = d.get("map") or {}
    for key in MAP_FILES:
        if isinstance(m.get(key), str):
            f = Path(m[key])
            if not f.is_absolute() and where:
                f = Path(where).parent / f
            m[key] = f"{f.name}#{_file_digest(str(f))}"
    return d


def task_id(kind: str, scenario_dict: dict[str, Any], params: dict[str, Any], planner: str, tour: str,
            time_limit_s: float | None, seed: int, trials: int,
            planner_options: Mapping[str, Any] | None = None) -> str:
    """Stable content hash of a task (sha256 of canonical JSON, 16 hex digits); the
    planner's options are hashed only when there are some, so a task without them keeps
    the id it had before options existed."""
    content = {"schema": TASK_SCHEMA, "kind": kind, "scenario": _identity(scenario_dict, kind), "params": params,
               "planner": planner, "tour": tour, "time_limit_s": time_limit_s, "seed": seed, "trials": trials}
    if planner_options:  # as JSON values: np.int64(3) is the same task as 3, a date no task at all
        content["planner_options"] = json_value(dict(planner_options), "planner_options")
    blob = json.dumps(content, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _resolve_scenario(name: str, spec: SweepSpec):
    from gasbench.scenario import load_scenario

    try:
        if name.endswith((".yaml", ".yml")) and spec.path and not Path(name).is_absolute():
            local = Path(spec.path).parent / name
            if local.exists():
                return load_scenario(local)
        return load_scenario(name)
    except GasbenchError as exc:
        raise GasbenchError(f"{spec.path or spec.name}: scenarios: {exc}") from None


_FILE_KEYS = tuple(f"map.{key}" for key in MAP_FILES)


def _spec_files(values: Mapping[str, Any], spec: SweepSpec, where: str) -> dict[str, Any]:
    """``values`` with relative map files (``map.ros``, ``map.pipes``) taken from the spec's
    folder, as a user writing the spec means them; a missing file is an error naming it."""
    out = dict(values)
    for key in _FILE_KEYS:
        v = out.get(key)
        if not isinstance(v, str):
            continue
        f = Path(v)
        if not f.is_absolute():
            f = (Path(spec.path).parent if spec.path else Path.cwd()) / f
        if not f.exists():
            raise file_not_found(f, key, where=where, value=v)
        out[key] = str(f.resolve())
    return out


def _trial_keys(values: Mapping[str, Any]) -> set[str]:
    """The dotted ``trials.*`` keys that ``values`` (overrides, or a grid block's axes) set,
    also when overrides write them as a ``trials: {seed: ...}`` mapping (a grid cannot:
    :func:`_grid_blocks`)."""
    keys = {k for k in values if k.startswith("trials.")}
    if isinstance(values.get("trials"), Mapping):
        keys |= {f"trials.{k}" for k in values["trials"]}
    return keys


def _check_trial_keys(spec: SweepSpec, keys: set[str], where: str) -> None:
    """Refuse ``trials.seed`` / ``trials.count`` (grid axes or overrides, ``where``) that
    would have no effect: on plan tasks (no trials), or where the spec's own ``seeds`` /
    ``trials`` decide."""
    for key, own in (("trials.seed", "seeds"), ("trials.count", "trials")):
        if key not in keys:
            continue
        if spec.kind != "run":
            raise GasbenchError(f"{where}: '{key}' has no effect on kind '{spec.kind}' tasks (plans "
                                "have no trials); set it in a kind 'run' spec")
        if getattr(spec, own):
            raise GasbenchError(f"{where}: '{key}' and the spec's '{own}' both set the trials; "
                                f"keep one of them")


def _check_disjoint_trials(where: str, tasks: Sequence[Task]) -> None:
    """Run tasks of one condition (scenario, planner, swept values but the trial seed)
    are replicates, summed in the report; two whose trial ranges ``seed .. seed +
    trials - 1`` share a trial would count it twice, as if it were another trial."""
    groups: dict[tuple, list[Task]] = collections.defaultdict(list)
    for t in tasks:
        if t.kind == "run":
            cond = json.dumps({k: v for k, v in t.params.items() if k != "trials.seed"}, sort_keys=True)
            groups[(t.scenario, t.planner, cond)].append(t)
    for group in groups.values():
        for a, b in itertools.pairwise(sorted(group, key=lambda t: t.seed)):
            if b.seed < a.seed + a.trials:
                raise GasbenchError(f"{where}: the tasks of seeds {a.seed} ({a.trials} trials) and {b.seed} both "
                                    f"run trial {b.seed} of one condition, which the report would count twice; "
                                    f"space the seeds at least {a.trials} apart (e.g. {a.seed}, "
                                    f"{a.seed + a.trials}, ...)")


def _planner_runs(spec: SweepSpec, block: Mapping[str, tuple[Any, ...]]
                  ) -> Iterator[tuple[str, dict[str, Any], dict[str, Any]]]:
    """(planner, its swept option values by grid key, its options) of every planner run of
    a grid block: one per combination of the block's option axes of that planner (one run
    for a planner without any), its options the spec's fixed ones and the swept values
    (each checked when the spec was loaded; no built-in option depends on another)."""
    for planner in spec.block_planners(block):
        axes = [k for k in block if (option_axis(k) or ("",))[0] == planner]
        fixed = spec.planner_options.get(planner, {})
        for combo in itertools.product(*(block[k] for k in axes)):
            swept = dict(zip(axes, combo, strict=True))
            yield planner, swept, {**fixed, **{option_axis(k)[1]: v for k, v in swept.items()}}


def expand(spec: SweepSpec) -> list[Task]:
    """All tasks of a spec, in a fixed order (scenario, grid block, grid product, planner,
    its option axes' product, seed); duplicates (same id) kept once.  Every combination is validated against the
    scenario here, so a bad key or value fails before anything runs."""
    from gasbench.scenario import apply_overrides

    tasks: dict[str, Task] = {}
    where = spec.path or spec.name
    for sc_name in spec.scenarios:
        base = _resolve_scenario(sc_name, spec)
        # the overrides and each grid combination go in as one change, so that e.g. the
        # overrides' map.pipes and a grid's map.ros are one map with its pipes
        fixed = _spec_files(spec.overrides, spec, f"{where}: overrides") if spec.overrides else {}
        _check_trial_keys(spec, _trial_keys(spec.overrides), f"{where}: overrides")
        for block in spec.grid:
            keys = [k for k in block if k != BLOCK_PLANNERS and option_axis(k) is None]
            _check_trial_keys(spec, _trial_keys(block), f"{where}: grid")
            for combo in itertools.product(*(block[k] for k in keys)):
                params = dict(zip(keys, combo, strict=True))
                label = ", ".join(f"{k}={v!r}" for k, v in params.items())
                given = {**fixed, **_spec_files(params, spec, f"{where}: grid ({label})")}
                at = (f"{where}: {'overrides and ' if fixed else ''}grid ({label})" if params
                      else f"{where}: overrides")
                scenario = apply_overrides(base, given, where=at) if given else base
                # The trial seeds and count of this combination (a grid may sweep them).
                seeds = spec.seeds or (scenario.trials.seed,)
                n_trials = (spec.trials or scenario.trials.count) if spec.kind == "run" else 0
                sd = json.loads(json.dumps(scenario.to_dict()))
                params = json.loads(json.dumps(params))
                for planner, swept, opts in _planner_runs(spec, block):
                    for seed in seeds:
                        s = int(seed) if spec.kind == "run" else 0
                        task_params = {**params, **swept}
                        tid = task_id(spec.kind, sd, task_params, planner, spec.tour, spec.time_limit_s, s,
                                      n_trials, opts)
                        tasks.setdefault(tid, Task(
                            id=tid, sweep=spec.name, kind=spec.kind, scenario=scenario.name, params=task_params,
                            planner=planner, tour=spec.tour, time_limit_s=spec.time_limit_s, seed=s,
                            trials=n_trials, scenario_dict=sd, timeout_s=spec.timeout_s, planner_options=opts))
    _check_disjoint_trials(where, list(tasks.values()))
    return list(tasks.values())


# -- the worker side --------------------------------------------------------------------

class TaskTimeoutError(BaseException):
    """A task ran past its ``timeout_s``.

    A ``BaseException`` (like ``KeyboardInterrupt``), so that the per-trial and
    per-stage ``except Exception`` handlers that record a failure and go on cannot
    swallow it: the deadline ends the task, and the task is recorded as ``timeout``.
    """


#: [s] between repeats of a deadline's alarm, until its exception reaches the task.
DEADLINE_REPEAT_S = 0.05


@contextlib.contextmanager
def _deadline(seconds: float | None) -> Iterator[None]:
    """Raise :class:`TaskTimeoutError` after ``seconds`` (main thread only; elsewhere a no-op).

    The alarm repeats every ``DEADLINE_REPEAT_S`` until its exception gets out: one
    raised while the interpreter runs a gc callback or a ``__del__`` is swallowed there
    ("Exception ignored in ..."), and the task would otherwise run on to its end.
    """
    if not seconds or threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return
    active = [True]

    def fire(signum: int, frame: Any) -> None:
        if not active[0]:
            return  # a late alarm while the deadline is being taken down
        signal.setitimer(signal.ITIMER_REAL, DEADLINE_REPEAT_S)
        raise TaskTimeoutError(f"task exceeded its timeout of {seconds:g} s")

    old = signal.signal(signal.SIGALRM, fire)
    try:
        try:
            signal.setitimer(signal.ITIMER_REAL, seconds)
        except OverflowError:  # longer than the platform's timer holds: checked after the task returns
            pass
        yield
    finally:
        while True:  # an alarm may land in here too: retry until the deadline is down
            try:
                active[0] = False
                signal.setitimer(signal.ITIMER_REAL, 0)
                signal.signal(signal.SIGALRM, old)
                break
            except TaskTimeoutError:
                continue


def _num(v: Any) -> Any:
    """numpy scalars → Python numbers (JSON-ready)."""
    if hasattr(v, "item"):
        v = v.item()
    return v


def _plan_metrics(res: Any) -> tuple[dict[str, Any], dict[str, float]]:
    cov, tour, plan, prob = res.cover, res.tour, res.plan, res.problem
    ts = prob.scenario.sensing.sensing_time
    metrics = {
        "free_cells": int(prob.grid.n_free), "candidates": int(prob.cands.n), "nnz": int(prob.cands.nnz),
        "configurations": int(cov.n_selected), "objective_s": float(cov.objective),
        "lower_bound_s": float(cov.lower_bound),
        "lower_bound_configurations": float(cov.lower_bound) / ts if ts > 0 else math.nan,
        "cover_status": str(cov.status), "tour_cost_s": float(tour.cost),
        "mission_time_s": float(plan.mission_time_s),
    }
    timings = {f"{k}_s": float(v) for k, v in plan.timings.items()}
    timings["planning_s"] = float(sum(plan.timings.values()))
    return metrics, timings


_TRIAL_SUMS = ("sources", "detected", "missed", "false_positives", "false_negatives", "positives")


def _run_metrics(task: Task, scenario: Any, res: Any) -> tuple[dict[str, Any], list[dict[str, Any]], str]:
    from gasbench.evaluate import run_trials

    seeds = list(range(task.seed, task.seed + task.trials))
    trials, _, sources = run_trials(scenario, res.plan, res.problem.grid, res.problem.cands, seeds,
                                    planner=task.planner, workers=1)
    ok = trials[trials["status"] == "ok"]
    m: dict[str, Any] = {"trials": len(trials), "trials_ok": len(ok)}
    for key in _TRIAL_SUMS:
        m[key] = int(ok[key].sum()) if len(ok) else 0
    # covered leaks whose own gas cannot reach the threshold on any covering beam
    m["below_limit"] = int((sources["margin"] < 1).sum()) if len(sources) else 0
    m["detection_rate"] = m["detected"] / m["sources"] if m["sources"] else math.nan
    n = max(len(ok), 1)
    m["false_positives_per_trial"] = m["false_positives"] / n
    m["false_negatives_per_trial"] = m["false_negatives"] / n
    m["run_mission_time_s"] = float(ok["mission_time_s"].mean()) if len(ok) else math.nan
    rows = [{k: _num(v) for k, v in r.items() if k != "wall_time_s"} for r in trials.to_dict("records")]
    bad = trials[trials["status"] != "ok"]
    err = f"{len(bad)} of {len(trials)} trial(s) failed; first: {bad['error'].iloc[0]}" if len(bad) else ""
    return m, rows, err


def _where(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return ""
    f = tb[-1]
    return f" (at {Path(f.filename).name}:{f.lineno} in {f.name})"


def _worker_name() -> str:
    name = f"{socket.gethostname()}:{os.getpid()}"
    if "distributed" in sys.modules:
        with contextlib.suppress(Exception):
            from distributed import get_worker

            name = f"{name} {get_worker().address}"
    return name


def run_task(task: Task) -> dict[str, Any]:
    """Execute one task and return its ledger row; never raises for a failing task.

    ``plan``: plan the scenario with the task's planner and report cover/tour metrics.
    ``run``: plan once, then ``task.trials`` simulated trials from ``task.seed``; metrics
    are sums (sources, detected, FP, FN) and rates over the trials that ran.
    """
    from gasbench.pipeline import plan_scenario
    from gasbench.scenario import scenario_from_dict

    t0, c0 = time.perf_counter(), time.process_time()
    row: dict[str, Any] = {"task_id": task.id, "metrics": {}, "timings": {}, "trials": None,
                           "status": "ok", "error": "", "worker": _worker_name()}
    try:
        with _deadline(task.timeout_s):
            sd = dict(task.scenario_dict)
            scenario = scenario_from_dict(sd, where=f"task {task.id}", path=sd.pop("path", "") or "")
            res = plan_scenario(scenario, planner=task.planner, tour=task.tour, time_limit=task.time_limit_s,
                                cover_options=task.planner_options)
            metrics, timings = _plan_metrics(res)
            if task.kind == "run":
                t1 = time.perf_counter()
                run_m, rows, err = _run_metrics(task, scenario, res)
                metrics.update(run_m)
                timings["trials_s"] = time.perf_counter() - t1
                row["trials"] = rows
                if err:
                    row.update(status="error", error=err)
            row["metrics"], row["timings"] = metrics, timings
    except TaskTimeoutError as exc:
        row.update(status="timeout", error=str(exc))
    except GasbenchError as exc:  # bad input: its message names the file, key or value
        row.update(status="error", error=str(exc))
    except (Exception, SystemExit) as exc:  # sys.exit() in library code ends the task, not the sweep
        row.update(status="error", error=f"{type(exc).__name__}: {exc}{_where(exc)}")
    row["duration_s"] = time.perf_counter() - t0
    row["timings"]["task_cpu_s"] = time.process_time() - c0  # < duration_s when the CPU is shared
    if task.timeout_s and row["duration_s"] > task.timeout_s and row["status"] == "ok":
        row.update(status="timeout", error=f"task took {row['duration_s']:.1f} s, over its timeout of "
                                           f"{task.timeout_s:g} s (checked after it returned)")
    return row


def _quiet_worker() -> None:
    """Local worker initializer: native libraries (HiGHS, pybullet) print banners on fd 1;
    send the worker's stdout to /dev/null so the driver's progress line stays readable."""
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)


def local_executor(workers: int) -> cf.ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes (spawn: no inherited PyBullet/HiGHS state)."""
    import multiprocessing as mp

    return cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                  initializer=_quiet_worker)


# -- the ledger -----------------------------------------------------------------------

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS tasks (
    task_id TEXT PRIMARY KEY,
    sweep TEXT NOT NULL, kind TEXT NOT NULL, scenario TEXT NOT NULL, planner TEXT NOT NULL,
    seed INTEGER NOT NULL, n_trials INTEGER NOT NULL,
    params TEXT NOT NULL,            -- JSON: the swept values by dotted key
    metrics TEXT NOT NULL,           -- JSON: what the task's inputs determine
    timings TEXT NOT NULL,           -- JSON: wall-clock seconds per stage
    trials TEXT,                     -- JSON list of trial rows (run tasks)
    status TEXT NOT NULL CHECK (status IN ({', '.join(f"'{s}'" for s in STATUSES)})),
    error TEXT NOT NULL,
    duration_s REAL, worker TEXT, attempts INTEGER NOT NULL, session INTEGER, finished TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS sessions (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    started TEXT NOT NULL, finished TEXT, wall_s REAL, command TEXT, executor TEXT,
    planned INTEGER, skipped INTEGER, done INTEGER, outcome TEXT
);
"""


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


class Ledger:
    """``DIR/results.sqlite``: one row per finished task, written only by the driver.

    WAL mode, one committed transaction per row: a crash or Ctrl-C loses at most the
    tasks in flight, and readers (``gasbench report``) never block the sweep.
    """

    def __init__(self, path: str | Path, readonly: bool = False):
        """Open the ledger (``readonly``: it must exist).  A file that is not a gasbench
        ledger (not SQLite, or SQLite without its tables) is a :class:`GasbenchError`
        naming it, and is left as it is."""
        self.path = Path(path)
        self.readonly = readonly
        if self.path.is_dir():
            raise GasbenchError(f"{self.path}: the sweep ledger is a folder, not a file")
        if readonly and not self.path.exists():
            raise GasbenchError(f"no sweep ledger at {self.path}")
        if not readonly:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.con = (sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=30) if readonly
                        else sqlite3.connect(self.path, timeout=30))
        except sqlite3.Error as exc:
            raise GasbenchError(f"{self.path}: cannot open the sweep ledger ({exc})") from None
        self._probe(readonly)
        if readonly:
            return
        try:
            self.con.execute("PRAGMA journal_mode=WAL")
            self.con.execute("PRAGMA synchronous=NORMAL")
            self.con.executescript(_SCHEMA)
        except sqlite3.DatabaseError as exc:
            raise GasbenchError(f"{self.path}: not a usable sweep ledger ({exc})") from None

    def _probe(self, readonly: bool) -> None:
        """Read the file's tables before anything is written: a file that is not SQLite, or
        another program's database, is refused (and closed untouched)."""
        try:
            tables = {r[0] for r in self.con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        except sqlite3.DatabaseError as exc:
            self.con.close()
            raise GasbenchError(f"{self.path} is not a gasbench sweep ledger (SQLite): {exc}; it was left "
                                "untouched: move it away or use another sweep folder") from None
        missing = [t for t in ("meta", "tasks", "sessions") if t not in tables]
        if (readonly and missing) or (tables and "tasks" in missing):
            self.con.close()
            what = ("an empty file" if self.path.stat().st_size == 0
                    else f"an SQLite database without the table(s) {', '.join(missing)}")
            raise GasbenchError(f"{self.path} is not a gasbench sweep ledger (SQLite): it is {what}; it was "
                                "left untouched: move it away or use another sweep folder")

    def __enter__(self) -> Ledger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection.  The driver's connection first leaves WAL mode, which
        folds the write-ahead log into the file: a read-only reader (``gasbench report``)
        of a WAL database leaves ``-wal`` and ``-shm`` files it cannot remove beside it.
        Busy (a reader still open): the ledger stays in WAL mode, which is harmless."""
        if not self.readonly:
            try:
                self.con.execute("PRAGMA journal_mode=DELETE")
            except sqlite3.Error:
                pass
        self.con.close()

    def get_meta(self, key: str) -> Any:
        row = self.con.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    def set_meta(self, key: str, value: Any) -> None:
        with self.con:
            self.con.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value, default=str)))

    def finished(self) -> dict[str, str]:
        """task id → status of every recorded task."""
        return dict(self.con.execute("SELECT task_id, status FROM tasks").fetchall())

    def record(self, task: Task, row: Mapping[str, Any], attempts: int = 1, session: int | None = None) -> None:
        """Insert (or, for a retried failure, replace) the task's row; one transaction."""
        with self.con:
            self.con.execute(
                "INSERT OR REPLACE INTO tasks VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (task.id, task.sweep, task.kind, task.scenario, task.planner, task.seed, task.trials,
                 json.dumps(task.params, sort_keys=True), json.dumps(row.get("metrics") or {}, sort_keys=True),
                 json.dumps(row.get("timings") or {}, sort_keys=True),
                 None if row.get("trials") is None else json.dumps(row["trials"]),
                 row["status"], row.get("error") or "", row.get("duration_s"), row.get("worker"), attempts,
                 session, _now()))

    def begin_session(self, command: str, executor: str, planned: int, skipped: int) -> int:
        with self.con:
            cur = self.con.execute(
                "INSERT INTO sessions (started, command, executor, planned, skipped, done, outcome) "
                "VALUES (?, ?, ?, ?, ?, 0, 'running')", (_now(), command, executor, planned, skipped))
        return int(cur.lastrowid)

    def end_session(self, session: int, wall_s: float, done: int, outcome: str) -> None:
        with self.con:
            self.con.execute("UPDATE sessions SET finished = ?, wall_s = ?, done = ?, outcome = ? WHERE id = ?",
                             (_now(), wall_s, done, outcome, session))

    def close_stale_sessions(self) -> None:
        """Mark sessions left 'running' by a driver that was killed (call under the lock)."""
        with self.con:
            self.con.execute("UPDATE sessions SET outcome = 'killed' WHERE outcome = 'running'")

    def rows(self) -> list[dict[str, Any]]:
        """Every task row with JSON columns decoded."""
        cur = self.con.execute("SELECT * FROM tasks ORDER BY rowid")
        names = [d[0] for d in cur.description]
        out = []
        for values in cur.fetchall():
            r = dict(zip(names, values, strict=True))
            for key in ("params", "metrics", "timings", "trials"):
                r[key] = None if r[key] is None else json.loads(r[key])
            out.append(r)
        return out

    def sessions(self) -> list[dict[str, Any]]:
        cur = self.con.execute("SELECT * FROM sessions ORDER BY id")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, v, strict=True)) for v in cur.fetchall()]


# -- the driver -----------------------------------------------------------------------

def _check_same_sweep(out: Path, previous: Mapping[str, Any] | None, spec: SweepSpec) -> None:
    """One folder, one sweep: its report summarises one kind over one set of axes, so a
    ledger made by another sweep (name or kind; ``previous`` is its ``spec`` meta) is refused."""
    made_by = previous.get("spec", {}) if previous else {}
    if made_by.get("name") not in (None, spec.name) or made_by.get("kind") not in (None, spec.kind):
        raise GasbenchError(f"{out}: this folder holds sweep '{made_by.get('name')}' ({made_by.get('kind')} "
                            f"tasks), not '{spec.name}' ({spec.kind}); give this sweep its own --out")


def _check_schema(ledger: Ledger) -> None:
    """Refuse to add tasks to a ledger whose ids were made another way: the same task
    would be recorded (and reported) twice under two ids."""
    stored = ledger.get_meta("task_schema") or 1  # ledgers before the key: schema 1
    if ledger.finished() and stored != TASK_SCHEMA:
        raise GasbenchError(f"{ledger.path}: its tasks have ids of task schema {stored}, this gasbench makes "
                            f"schema {TASK_SCHEMA}; resuming would run and count them again under new ids. "
                            "Give the sweep a new --out (`gasbench report` still reads this one)")


@contextlib.contextmanager
def _driver_lock(out_dir: Path) -> Iterator[None]:
    """One driver per sweep folder: an exclusive ``flock`` on ``DIR/.driver.lock``,
    released by the OS when the driver exits or is killed."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    out_dir.mkdir(parents=True, exist_ok=True)
    fd = os.open(out_dir / ".driver.lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise GasbenchError(f"another gasbench sweep is writing to {out_dir} "
                                f"(pid {os.pread(fd, 32, 0).decode(errors='replace').strip() or '?'})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        os.close(fd)


@dataclasses.dataclass
class SweepSummary:
    """What one :func:`run_sweep` call did."""

    total: int                       # tasks in the sweep
    skipped: int                     # already in the ledger
    done: int = 0                    # recorded by this call
    ok: int = 0
    error: int = 0
    timeout: int = 0
    wall_s: float = 0.0
    busy_s: float = 0.0              # Σ task durations measured in the workers
    retried: int = 0                 # resubmissions after a lost worker

    @property
    def tasks_per_s(self) -> float:
        return self.done / self.wall_s if self.wall_s > 0 else math.nan


ExecutorLike = cf.Executor | Callable[[], cf.Executor]


def _lost_row(task: Task, exc: BaseException) -> dict[str, Any]:
    return {"task_id": task.id, "status": "error", "worker": None, "duration_s": None,
            "error": f"worker lost: {type(exc).__name__}: {exc}".rstrip(": ")}


def _shutdown(ex: cf.Executor) -> None:
    try:
        ex.shutdown(wait=False, cancel_futures=True)  # type: ignore[call-arg]
    except TypeError:                   # executors without cancel_futures (Dask's)
        ex.shutdown(wait=False)


def run_sweep(
    tasks: Sequence[Task],
    out_dir: str | Path,
    executor: ExecutorLike | None = None,
    *,
    workers: int = 1,
    max_inflight: int | None = None,
    max_attempts: int = 2,
    retry_failed: bool = False,
    max_tasks: int | None = None,
    on_result: Callable[[Task, dict[str, Any]], None] | None = None,
    command: str = "",
    executor_name: str = "",
    meta: Mapping[str, Any] | None = None,
) -> SweepSummary:
    """Run the tasks not yet in ``out_dir/results.sqlite`` and record one row each.

    Args:
        executor: a ``concurrent.futures.Executor`` (owned by the caller), or a
            zero-argument factory (this call owns and shuts down what it makes; a broken
            pool is replaced by a fresh one).  Default: :func:`local_executor` (workers).
        workers: local worker processes when ``executor`` is None.
        max_inflight: tasks submitted but not finished (default ``2 * workers``, >= 2).
        max_attempts: a task whose worker died is resubmitted until this many attempts,
            then recorded as an ``error`` row ("worker lost ...").  When a local pool
            breaks with several tasks in flight, none of them is charged: they rerun one
            at a time, so only the task that breaks a pool alone uses up its attempts.
        retry_failed: also rerun tasks recorded as error/timeout.
        max_tasks: stop after submitting this many new tasks.
        on_result: called in the driver after each row is committed.
        meta: extra key/values for the ledger's meta table (spec, versions, ...).

    Raises:
        KeyboardInterrupt: after cancelling queued work and closing the session; every
            row committed before stays in the ledger.
    """
    if isinstance(executor, cf.Executor):
        given: cf.Executor | None = executor
        factory: Callable[[], cf.Executor] | None = None
    else:
        given = None
        factory = executor if executor is not None else (lambda: local_executor(workers))
    window = max_inflight or max(2, 2 * workers)
    with _driver_lock(Path(out_dir)):
        return _drive(tasks, Path(out_dir), given, factory, window, max_attempts, retry_failed, max_tasks,
                      on_result, command, executor_name, meta)


def _prepare_ledger(ledger: Ledger, tasks: Sequence[Task], meta: Mapping[str, Any] | None) -> None:
    """Check the ledger can take these tasks and write what the report reads: these
    tasks' rows (not earlier specs'), their swept keys, their kind, and ``meta``."""
    _check_schema(ledger)
    ledger.set_meta("task_schema", TASK_SCHEMA)
    ledger.set_meta("task_ids", sorted(t.id for t in tasks))
    ledger.set_meta("swept", list(dict.fromkeys(k for t in tasks for k in t.params)))
    ledger.set_meta("tasks", len(tasks))
    if tasks:
        ledger.set_meta("kind", tasks[0].kind)
    ledger.close_stale_sessions()
    for k, v in (meta or {}).items():
        ledger.set_meta(k, v)


def _tasks_to_run(tasks: Sequence[Task], recorded: Mapping[str, str], retry_failed: bool,
                  max_tasks: int | None) -> tuple[collections.deque[Task], int]:
    """The tasks this session runs, in order, and how many are skipped as recorded.

    ``recorded``: task id → status already in the ledger; an ``ok`` row is always
    skipped, a failed one unless ``retry_failed``.  ``max_tasks`` caps the run list (the
    tasks it leaves out are not counted as skipped)."""
    skip = {tid for tid, st in recorded.items() if st == "ok" or not retry_failed}
    todo = collections.deque(t for t in tasks if t.id not in skip)
    if max_tasks is None:
        return todo, len(tasks) - len(todo)
    return collections.deque(itertools.islice(todo, max_tasks)), sum(t.id in skip for t in tasks)


class _Dispatch:
    """The tasks of one driver session in motion: queued (``todo``), submitted and not
    finished (``inflight``), and the worker-loss bookkeeping between them.  Every row it
    takes is committed to the ledger at once and counted in ``summary``."""

    def __init__(self, ledger: Ledger, session: int, summary: SweepSummary, todo: collections.deque[Task],
                 max_attempts: int, on_result: Callable[[Task, dict[str, Any]], None] | None):
        self.ledger, self.session, self.summary = ledger, session, summary
        self.todo = todo
        self.max_attempts, self.on_result = max_attempts, on_result
        self.inflight: dict[cf.Future, Task] = {}
        self.attempts: collections.Counter[str] = collections.Counter()
        # Tasks lost together when a pool broke: any of them may have broken it, so none
        # is charged an attempt; they rerun one at a time until each settles alone.
        self.suspects: set[str] = set()

    def busy(self) -> bool:
        """Whether any task is still queued or in flight."""
        return bool(self.todo or self.inflight)

    def take(self, task: Task, row: dict[str, Any]) -> None:
        """Commit a finished task's row, count it and tell ``on_result``."""
        self.suspects.discard(task.id)
        self.ledger.record(task, row, self.attempts[task.id] + 1, self.session)
        self.summary.done += 1
        setattr(self.summary, row["status"], getattr(self.summary, row["status"]) + 1)
        self.summary.busy_s += float(row.get("duration_s") or 0.0)
        if self.on_result is not None:
            self.on_result(task, row)

    def lost(self, task: Task, exc: BaseException, charge: bool = True) -> None:
        """A task whose worker died: queue it again at the front, or, once it has used up
        ``max_attempts``, record it as a "worker lost" error.  ``charge=False``: it was lost
        with others (a suspect), so the attempt does not count."""
        if not charge:
            self.suspects.add(task.id)
            self.summary.retried += 1
            self.todo.appendleft(task)
            return
        self.attempts[task.id] += 1
        if self.attempts[task.id] < self.max_attempts:
            self.summary.retried += 1
            self.todo.appendleft(task)
        else:
            self.attempts[task.id] -= 1  # take() adds one back
            self.take(task, _lost_row(task, exc))

    def submit(self, ex: cf.Executor | None, window: int) -> bool:
        """Submit queued tasks until ``window`` are in flight (one while there are
        suspects); False when the executor refused one (it is broken; the task stays queued)."""
        while self.todo and len(self.inflight) < (1 if self.suspects else window):
            task = self.todo.popleft()
            try:
                assert ex is not None
                self.inflight[ex.submit(run_task, task)] = task
            except (cf.BrokenExecutor, RuntimeError):
                self.todo.appendleft(task)
                return False
        return True

    def collect(self) -> list[tuple[Task, BaseException]]:
        """Wait up to 0.5 s for tasks in flight and settle those that finished; return the
        casualties of a broken pool (empty while the pool works)."""
        casualties: list[tuple[Task, BaseException]] = []
        if not self.inflight:
            return casualties
        finished, _ = cf.wait(list(self.inflight), timeout=0.5, return_when=cf.FIRST_COMPLETED)
        for fut in finished:
            task = self.inflight.pop(fut)
            try:
                row = fut.result()
            except cf.BrokenExecutor as exc:
                casualties.append((task, exc))
            except Exception as exc:  # KilledWorker, CancelledError, pickling, ...
                self.lost(task, exc)
            else:
                self.take(task, row)
        return casualties

    def settle_broken_pool(self, casualties: list[tuple[Task, BaseException]]) -> None:
        """The pool is gone: settle every future it still holds, then queue its casualties
        again (charged an attempt only when a single one could have broken the pool)."""
        for fut in cf.as_completed(list(self.inflight)):
            task = self.inflight.pop(fut)
            try:
                self.take(task, fut.result())
            except cf.BrokenExecutor as exc:
                casualties.append((task, exc))
            except Exception as exc:
                self.lost(task, exc)
        for task, exc in casualties:  # one casualty broke the pool itself
            self.lost(task, exc, charge=len(casualties) == 1)


def _replace_executor(ex: cf.Executor | None, factory: Callable[[], cf.Executor] | None,
                      queued: int) -> cf.Executor:
    """A fresh executor from ``factory`` after ``ex`` broke (shut down first); a broken
    executor the caller gave (no factory) ends the sweep with ``queued`` tasks not run."""
    if factory is None:
        raise GasbenchError(f"the executor broke; {queued} task(s) not run. "
                            "Rerun the same command to resume.")
    if ex is not None:
        _shutdown(ex)
    return factory()


def _drive(tasks: Sequence[Task], out_dir: Path, given: cf.Executor | None,
           factory: Callable[[], cf.Executor] | None, window: int, max_attempts: int, retry_failed: bool,
           max_tasks: int | None, on_result: Callable[[Task, dict[str, Any]], None] | None, command: str,
           executor_name: str, meta: Mapping[str, Any] | None) -> SweepSummary:
    """The driver loop of :func:`run_sweep` (holding the folder's lock): keep the window
    full, record what finishes, replace a pool that breaks; the session row says how it ended."""
    ledger = Ledger(out_dir / LEDGER_NAME)
    t0 = time.perf_counter()
    try:
        _prepare_ledger(ledger, tasks, meta)
        todo, skipped = _tasks_to_run(tasks, ledger.finished(), retry_failed, max_tasks)
        summary = SweepSummary(total=len(tasks), skipped=skipped)
        session = ledger.begin_session(command, executor_name or ("local" if given is None else "executor"),
                                       len(todo), summary.skipped)
        dispatch = _Dispatch(ledger, session, summary, todo, max_attempts, on_result)
        ex: cf.Executor | None = None
        if todo:
            ex = given if given is not None else factory()
        outcome = "done"
        try:
            while dispatch.busy():
                refused = not dispatch.submit(ex, window)
                casualties = dispatch.collect()
                if refused or casualties:
                    dispatch.settle_broken_pool(casualties)
                    ex = _replace_executor(ex, factory, len(dispatch.todo))
        except KeyboardInterrupt:
            outcome = "interrupted"
            for fut in dispatch.inflight:
                fut.cancel()
            raise
        except BaseException:
            outcome = "failed"
            raise
        finally:
            if given is None and ex is not None:
                _shutdown(ex)
            summary.wall_s = time.perf_counter() - t0
            ledger.end_session(session, summary.wall_s, summary.done, outcome)
    finally:
        ledger.close()
    return summary


# -- command line ---------------------------------------------------------------------

def _parse_grid_override(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise GasbenchError(f"--grid expects KEY=V1,V2,... (e.g. map.random.n=3,6,9), got {text!r}")
    value = value.strip()
    try:
        if value.startswith(("[", "{")):
            parsed = load_yaml(value)
        else:
            parsed = [load_yaml(v) for v in value.split(",")]
    except yaml.YAMLError as exc:
        why = f" ({str(exc).splitlines()[0]})" if "duplicate key" in str(exc) else ""
        raise GasbenchError(f"--grid {key}: cannot read the values {value!r}{why}") from None
    return key.strip(), parsed


def _unfix_option(data: dict[str, Any], key: str) -> None:
    """``--grid planner_options.PLANNER.KEY=...`` replaces that option where the spec
    (``data``, a spec dict) fixes it: out of its ``planner_options``, which otherwise
    refuse an option both fixed and swept."""
    planner, option = option_axis(key) or ("", "")
    fixed = data.get("planner_options") or {}
    if option in fixed.get(planner, {}):
        del fixed[planner][option]
        if not fixed[planner]:
            del fixed[planner]


def _spec_for_args(args: argparse.Namespace) -> tuple[SweepSpec, Path]:
    """The effective spec and the output folder of a ``gasbench sweep`` call."""
    stored = None
    if args.resume and args.out and Path(args.out).resolve() != Path(args.resume).resolve():
        raise GasbenchError(f"--resume {args.resume} and --out {args.out} name two folders; a resumed sweep "
                            "goes on in its own folder (give one of them)")
    if args.resume:
        out = Path(args.resume)
        if not (out / LEDGER_NAME).exists():
            raise GasbenchError(f"--resume {out}: no {LEDGER_NAME} there (start it with `gasbench sweep SPEC "
                                f"--out {out}`)")
        with Ledger(out / LEDGER_NAME, readonly=True) as led:
            stored = led.get_meta("spec")
        if stored is None:
            raise GasbenchError(f"--resume {out}: the ledger holds no spec")
    if args.spec is None and stored is None:
        raise GasbenchError("give a sweep spec (e.g. experiments/fig7.yaml) or --resume DIR")
    if args.spec is not None:
        spec = load_spec(args.spec)
    else:
        spec = spec_from_dict(stored["spec"], where=f"{args.resume} (stored spec)", path=stored.get("path", ""))
    data = spec.to_dict()
    changed = False
    for text in args.grid or []:
        key, values = _parse_grid_override(text)
        blocks = [b for b in data["grid"] if key in b] or data["grid"][:1] or [{}]
        for b in blocks:
            b[key] = values
        if not data["grid"]:
            data["grid"] = blocks
        _unfix_option(data, key)
        changed = True
    for flag, value in (("--time-limit", args.time_limit), ("--timeout", args.timeout)):
        check_time_limit(value, flag)  # worded as gasbench plan and compare word --time-limit
    if args.time_limit is not None:
        data["time_limit_s"], changed = args.time_limit, True
    if args.timeout is not None:
        data["timeout_s"], changed = args.timeout, True
    if changed:
        spec = spec_from_dict(data, where=f"{spec.path or spec.name} (with command-line changes)", path=spec.path)
    if args.resume:
        out = Path(args.resume)
    else:
        out = Path(args.out) if args.out else Path("runs") / "sweeps" / spec.name
    return spec, out


def _executor_for_args(args: argparse.Namespace) -> tuple[ExecutorLike, str, int, Callable[[], None]]:
    """(executor or factory, its name, the in-flight window, cleanup)."""
    if args.scheduler:
        if args.workers is not None:
            raise GasbenchError("--workers is for local processes; a Dask cluster (--scheduler) has its own workers")
        try:
            from distributed import Client
        except ImportError:
            raise GasbenchError("--scheduler needs Dask distributed: pip install 'gasbench[dist]'") from None
        try:
            client = Client(args.scheduler, timeout="15s")
        except (OSError, TimeoutError, ValueError) as exc:  # ValueError: an address Dask cannot parse
            raise GasbenchError(f"cannot connect to the Dask scheduler at {args.scheduler}: {exc}") from None
        threads = sum(client.nthreads().values()) or 1
        return client.get_executor(pure=False), f"dask {args.scheduler} ({threads} threads)", 2 * threads, \
            client.close
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise GasbenchError(f"--workers must be >= 1, got {workers}")
    name = f"local ({workers} process{'es' if workers != 1 else ''})"
    return (lambda: local_executor(workers)), name, 2 * workers, lambda: None


def _cmd_sweep(args: argparse.Namespace) -> int:
    spec, out = _spec_for_args(args)
    tasks = expand(spec)
    n_plan = len(tasks)
    if args.dry_run:
        if (out / LEDGER_NAME).exists():  # say now what the real run would refuse
            with Ledger(out / LEDGER_NAME, readonly=True) as led:
                _check_schema(led)
                _check_same_sweep(out, led.get_meta("spec"), spec)
        print(f"sweep {spec.name}: {n_plan} {spec.kind} task(s) → {out / LEDGER_NAME}")
        for t in tasks[:20]:
            print(f"  {t.id}  {t.scenario:<14} {t.planner:<9} seed {t.seed:<4} {json.dumps(t.params)}")
        if n_plan > 20:
            print(f"  ... and {n_plan - 20} more")
        return 0
    if args.max_tasks is not None and args.max_tasks < 1:
        raise GasbenchError(f"--max-tasks must be >= 1, got {args.max_tasks}")
    writable_folder(out, "sweep folder")
    previous = None
    if (out / LEDGER_NAME).exists():
        with Ledger(out / LEDGER_NAME, readonly=True) as led:
            _check_schema(led)
            previous = led.get_meta("spec")
            have = led.finished()
        _check_same_sweep(out, previous, spec)
        ids = {t.id for t in tasks}
        extra = sum(tid not in ids for tid in have)
        print(f"resuming {out}: {sum(t.id in have for t in tasks)} of {n_plan} task(s) already recorded"
              + (f"; {extra} recorded task(s) are not in this spec" if extra else ""), file=sys.stderr)
    executor, name, window, cleanup = _executor_for_args(args)
    meta = {"spec": {"spec": spec.to_dict(), "path": spec.path}, "versions": package_versions()}
    if previous is None:
        meta["created"] = _now()
    command = " ".join(["gasbench", *getattr(args, "argv", [])])
    progress: Progress | None = None
    summary: SweepSummary | None = None
    try:
        done_before: dict[str, str] = {}
        if (out / LEDGER_NAME).exists():
            with Ledger(out / LEDGER_NAME, readonly=True) as led:
                done_before = led.finished()
        skip = {t for t, s in done_before.items() if s == "ok" or not args.retry_failed}
        todo = sum(t.id not in skip for t in tasks)
        todo = min(todo, args.max_tasks) if args.max_tasks is not None else todo
        print(f"sweep {spec.name}: {n_plan} {spec.kind} task(s), {todo} to run on {name} → {out / LEDGER_NAME}",
              file=sys.stderr)
        progress = Progress(todo, "sweep") if todo else None
        summary = run_sweep(tasks, out, executor, max_inflight=window, retry_failed=args.retry_failed,
                            max_tasks=args.max_tasks, command=command, executor_name=name, meta=meta,
                            on_result=(lambda t, r: progress.step(r["status"])) if progress else None)
    except KeyboardInterrupt:
        with Ledger(out / LEDGER_NAME, readonly=True) as led:
            n = len(led.finished())
        print(f"\ninterrupted: {n} of {n_plan} task(s) are in {out / LEDGER_NAME}; "
              f"rerun the same command (or `gasbench sweep --resume {out}`) to continue", file=sys.stderr)
        return 130
    finally:
        cleanup()
    s = summary
    took = hms(s.wall_s) + (f" = {s.wall_s:.0f} s" if s.wall_s >= 60 else "")  # a clock under a minute is seconds
    print(f"{s.done} task(s) run in {took} ({s.tasks_per_s:.2f} tasks/s): "
          f"{s.ok} ok, {s.error} error, {s.timeout} timeout; {s.skipped} already done"
          + (f"; {s.retried} resubmitted after a lost worker" if s.retried else ""))
    print(f"ledger  {out / LEDGER_NAME}")
    print(f"next    gasbench report {out}")
    return 0 if s.error == 0 and s.timeout == 0 else 1


def _cmd_report(args: argparse.Namespace) -> int:
    from gasbench.report import write_report

    rep = write_report(Path(args.dir), out=Path(args.out) if args.out else None, figures=not args.no_figures)
    print(rep.text)
    for p in rep.files:
        print(f"wrote   {p}")
    return 0


def register_cli(sub: argparse._SubParsersAction, commands: dict[str, Callable[[argparse.Namespace], int]]) -> None:
    """Add ``gasbench sweep`` and ``gasbench report`` to the CLI's subparsers."""
    p = sub.add_parser(
        "sweep", help="run a parameter sweep (experiments/*.yaml) on local processes or a Dask cluster",
        description="Expand a sweep spec into tasks and run them in parallel; results go to DIR/results.sqlite, "
                    "one row per task. Rerunning into the same folder (or --resume DIR) skips finished tasks.",
    )
    p.add_argument("spec", nargs="?", help="sweep spec YAML (e.g. experiments/fig7.yaml)")
    p.add_argument("--out", metavar="DIR", help="sweep folder (default runs/sweeps/<spec name>)")
    p.add_argument("--resume", metavar="DIR", help="continue the sweep in DIR (its stored spec unless SPEC is given)")
    p.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask cluster instead (e.g. tcp://10.0.0.5:8786); needs gasbench[dist]")
    p.add_argument("--grid", action="append", metavar="KEY=V1,V2",
                   help="replace one grid axis in every grid block that has it (else add it to the first "
                        "block); repeatable, e.g. --grid map.random.n=3,6,9; a planner option: --grid "
                        "planner_options.conv-spp.patience=3,5,10 (replaces the spec's fixed value)")
    p.add_argument("--time-limit", type=float, metavar="S", help="replace the spec's time_limit_s (exact solvers)")
    p.add_argument("--timeout", type=float, metavar="S", help="replace the spec's per-task timeout_s")
    p.add_argument("--retry-failed", action="store_true", help="also rerun tasks recorded as error or timeout")
    p.add_argument("--max-tasks", type=int, metavar="N", help="run at most N new tasks, then stop")
    p.add_argument("--dry-run", action="store_true", help="list the tasks and exit")
    commands["sweep"] = _cmd_sweep

    p = sub.add_parser("report", help="summarise a sweep folder: CSV, pandas summary, figures (paper Fig. 7)",
                       description="Export DIR/results.sqlite to CSV, print a summary grouped by the swept "
                                   "parameters, and draw the sweep's figures.")
    p.add_argument("dir", metavar="DIR", help="a sweep folder (holding results.sqlite)")
    p.add_argument("--out", metavar="FIGDIR", help="where to write CSV and figures (default DIR)")
    p.add_argument("--no-figures", action="store_true", help="only CSV and the printed summary")
    commands["report"] = _cmd_report
