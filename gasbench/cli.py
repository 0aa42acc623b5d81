"""The ``gasbench`` command line.

``main(argv) -> int`` is callable from tests; bad input prints one line on stderr and
returns 2, so no traceback reaches a user for a mistake of theirs.
"""

from __future__ import annotations

import argparse
import io
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from gasbench import package_versions
from gasbench.errors import GasbenchError, file_not_found, float_text_hint, writable_folder

__all__ = ["main"]

_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {}


def _command(name: str):
    def deco(fn):
        _COMMANDS[name] = fn
        return fn
    return deco


def _out(text: str = "") -> None:
    print(text, flush=True)


# -- shared argument groups -------------------------------------------------------------

def _add_problem_args(p: argparse.ArgumentParser, scenario_required: bool = False) -> None:
    p.add_argument("scenario", nargs=None if scenario_required else "?",
                   help="scenario name (see `gasbench scenarios`), random-N[-sSEED], or a path to a .yaml")
    g = p.add_argument_group("map and sensing (override the scenario's; --map alone plans on the default scenario)")
    g.add_argument("--map", metavar="MAP.yaml", help="a ROS map_server yaml (overrides the scenario's map)")
    g.add_argument("--cell", type=float, metavar="M", help="planning cell size [m]")
    g.add_argument("--radius", type=float, metavar="M", help="sensing radius r [m]")
    g.add_argument("--fov", type=float, metavar="DEG", help="field of view φ [deg]")
    g.add_argument("--headings", type=int, metavar="N", help="number of headings |Θ|")
    g.add_argument("--exclude-unreachable", action="store_true",
                   help="leave free cells the robot cannot reach out of the plan (default: error)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="settings",
                   help="override a scenario value, e.g. --set sensing.min_range_m=0.5 --set gas.sigma_v_m_s=0.2 "
                        "(VALUE is read as YAML; repeatable; validated like the scenario file)")


def _add_planner_args(p: argparse.ArgumentParser, planners: Sequence[str], tours: Sequence[str]) -> None:
    p.add_argument("--planner", default="conv-spp", metavar="NAME",
                   help=f"which configurations: {', '.join(planners)} (default conv-spp), or a planner of "
                        "your own, FILE.py:FUNCTION or MODULE:FUNCTION")
    add_planner_option_arg(p)
    p.add_argument("--tour", default="improved", choices=list(tours), help="tour method (default improved)")
    p.add_argument("--time-limit", type=float, metavar="S", help="time limit of exact solvers [s]")


_OPTION_FLAG = "--planner-option"


def add_planner_option_arg(p: argparse.ArgumentParser, several: bool = False) -> None:
    """``--planner-option [PLANNER.]KEY=VALUE`` (repeatable) on a command's parser."""
    scope = (" A plain KEY goes to every listed planner that takes it (an error if none does); "
             "PLANNER.KEY to that planner only.") if several else ""
    p.add_argument(_OPTION_FLAG, action="append", default=[], metavar="[PLANNER.]KEY=VALUE" if several else "KEY=VALUE",
                   dest="planner_options",
                   help="an option of the planner, e.g. max_iterations=20 (conv-spp), mip_gap=0.01 (exact), "
                        f"seed=3 (random); VALUE is read as YAML; repeatable, each option once.{scope} "
                        "See README, Planner options.")


def _option_item(item: str) -> tuple[str | None, str, object]:
    """(planner or None, option, value) of one ``--planner-option [PLANNER.]KEY=VALUE``."""
    name, sep, text = item.partition("=")
    scope, _, key = name.strip().rpartition(".")
    if not sep or not key.isidentifier():
        raise GasbenchError(f"{_OPTION_FLAG} {item!r}: expected KEY=VALUE or PLANNER.KEY=VALUE, e.g. "
                            f"{_OPTION_FLAG} max_iterations=20")
    return scope or None, key, _yaml_value(_OPTION_FLAG, name.strip(), text)


def _option_targets(scope: str | None, key: str, planners: Sequence[str]) -> list[str]:
    """The planners a ``--planner-option`` goes to: ``scope``, else every one that takes ``key``."""
    from gasbench.errors import did_you_mean
    from gasbench.planners.zoo import check_option_names, planner_options

    if scope is not None:
        if scope not in planners:
            raise GasbenchError(f"{_OPTION_FLAG} {scope}.{key}: planner '{scope}' is not planned here"
                                f"{did_you_mean(scope, planners)}; the planners: {', '.join(planners)}")
        return [scope]
    takes = {p: planner_options(p) for p in planners}
    targets = [p for p, names in takes.items() if names is None or key in names]
    if targets:
        return targets
    if len(planners) == 1:
        check_option_names(planners[0], [key])  # the planner's own error, naming what it takes
    known = sorted({n for names in takes.values() for n in names or ()})
    listing = "; ".join(f"{p}: {', '.join(names) or 'none'}" for p, names in takes.items())
    raise GasbenchError(f"{_OPTION_FLAG} {key}: no planner here takes option {key!r}{did_you_mean(key, known)}; "
                        f"their options: {listing}")


def parse_planner_options(items: Sequence[str], planners: Sequence[str]) -> dict[str, dict[str, object]]:
    """``--planner-option`` items as options per planner (only planners given some), each
    checked by :func:`gasbench.planners.zoo.check_options` before any work: an option
    given twice, one no planner takes, or a bad value is a :class:`GasbenchError`."""
    from gasbench.planners.zoo import check_options

    out: dict[str, dict[str, object]] = {p: {} for p in planners}
    for item in items:
        scope, key, value = _option_item(item)
        for p in _option_targets(scope, key, planners):
            if key in out[p]:
                raise GasbenchError(f"{_OPTION_FLAG}: option {key!r} of planner '{p}' is given twice; give it once")
            out[p][key] = value
    checked = {}
    for p, opts in out.items():
        if not opts:
            continue
        try:
            checked[p] = check_options(p, opts)
        except GasbenchError:
            # a number YAML read as text (1e-3) that its option refuses: that option's
            # error, with the hint (not the hint on another option's error)
            for key, value in opts.items():
                hint = float_text_hint(value)
                if hint:
                    try:
                        check_options(p, {key: value})
                    except GasbenchError as own:
                        raise GasbenchError(f"{own}{hint}") from None
            raise
    return checked


def _scenario_from_args(args: argparse.Namespace):
    from gasbench.scenario import MAP_FILES, NAME_RULE, apply_overrides, load_scenario, valid_name

    if args.scenario is None and args.map is None:
        raise GasbenchError("give a scenario name or --map MAP.yaml (see `gasbench scenarios`)")
    base = load_scenario(args.scenario or "default")
    overrides: dict = {}
    settings = _parse_settings(getattr(args, "settings", []))
    for key in (f"map.{k}" for k in MAP_FILES):  # files named on the command line are where the user stands
        if isinstance(settings.get(key), str) and not Path(settings[key]).is_absolute():
            settings[key] = str(Path(settings[key]).resolve())
    if args.map is not None:
        mp = Path(args.map).resolve()
        if not mp.exists():
            raise file_not_found(mp, "--map")
        overrides["map.ros"] = str(mp)  # the scenario's own map keeps its pipes (apply_overrides)
        own = base.map.ros is not None and base.resolve(base.map.ros).resolve() == mp
        # another map leaves the scenario's pipes behind (apply_overrides), unless --set names some
        if base.gas.sources.pipes_only and not own and settings.get("map.pipes") is None:
            overrides["gas.sources.pipes_only"] = False
            if args.command in ("run", "compare"):
                print(f"gasbench {args.command}: note: {mp.name} has no pipe runs, so leaks are drawn along "
                      "all its walls (gas.sources.pipes_only: false)", file=sys.stderr)
        # results, and the trials' seeds, go by name: the map's (depot), or the scenario's and the
        # map's (indoor@depot); the scenario's own map keeps the scenario's name and trials
        if not own and "name" not in settings:
            overrides["name"] = name = mp.stem if args.scenario is None else f"{base.name}@{mp.stem}"
            if not valid_name(name):
                raise GasbenchError(f"--map {args.map}: the results would be named {name!r}, after the map's file, "
                                    f"which is no scenario name ({NAME_RULE}); pass --set name=NAME")
    for flag, key in (("cell", "map.cell_size_m"), ("radius", "sensing.radius_m"),
                      ("fov", "sensing.fov_deg"), ("headings", "sensing.headings")):
        value = getattr(args, flag)
        if value is not None:
            overrides[key] = value
    if args.exclude_unreachable:
        overrides["map.unreachable"] = "exclude"
    overrides.update(settings)
    return apply_overrides(base, overrides, where="command line") if overrides else base


def _parse_settings(items: Sequence[str]) -> dict[str, object]:
    """``--set KEY=VALUE`` pairs as dotted overrides; VALUE is a YAML scalar or list."""
    out: dict[str, object] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise GasbenchError(f"--set {item!r}: expected KEY=VALUE, e.g. --set sensing.min_range_m=0.5")
        out[key] = _yaml_value("--set", key, text)
    return out


def _yaml_value(flag: str, key: str, text: str) -> object:
    """The YAML value ``text`` of ``flag KEY=VALUE`` (None when empty), or an error naming both."""
    import yaml

    from gasbench.errors import load_yaml

    try:  # a mapping's repeated key is refused, as in a file
        return load_yaml(text) if text.strip() else None
    except yaml.YAMLError as exc:
        why = str(exc).splitlines()[0] if "duplicate key" in str(exc) else exc.__class__.__name__
        raise GasbenchError(f"{flag} {key}: value {text!r} is not valid YAML ({why})") from None


# -- commands -------------------------------------------------------------------------

@_command("scenarios")
def _cmd_scenarios(args: argparse.Namespace) -> int:
    from gasbench.scenario import SCENARIO_DIR, list_scenarios

    items = list_scenarios()
    width = max((len(k) for k in items), default=8)
    for name, desc in items.items():
        _out(f"{name:<{width}}  {desc}")
    _out(f"{'random-N':<{width}}  the paper's random N x N maps (10% obstacles); random-N-sSEED picks the map seed")
    _out(f"(from {SCENARIO_DIR})")
    return 0


@_command("inspect")
def _cmd_inspect(args: argparse.Namespace) -> int:
    from gasbench.candidates import build_candidates
    from gasbench.grid import save_ros_map
    from gasbench.pipeline import check_build_memory

    scenario = _scenario_from_args(args)
    # Where the output goes is checked before any work, so a bad path costs nothing.
    grid_dir = writable_folder(args.save_grid, "--save-grid") if args.save_grid else None
    target = None
    if args.save_visibility:
        target = Path(args.save_visibility)
        if target.suffix != ".npz":  # numpy would append it
            target = target.with_name(target.name + ".npz")
        if target.is_dir():
            raise GasbenchError(f"--save-visibility {target} is a folder; give a .npz file name")
        writable_folder(target.parent, "--save-visibility's folder")
    t0 = time.perf_counter()
    whole = scenario.load_grid(whole=True)  # unreachable cells are reported below, not refused
    t_grid = time.perf_counter() - t0
    cut, n_regions, start_what = scenario.unreachable_cells(whole)
    regions = _regions_line(scenario, int(cut.sum()), n_regions, start_what)
    # the counts, the candidates and the saved files are those of the grid planning uses:
    # with map.unreachable: exclude, the unreachable cells are unknown there
    grid = scenario.planning_grid(whole, cut)
    scenario.start_cell(grid)  # a start in a wall is refused here too, not only when planning
    check_build_memory(scenario, grid)
    cands = build_candidates(grid, scenario.geometry(grid.cell_size))
    rows, cols = grid.shape
    _out(f"scenario      {scenario.name}")
    _out(f"grid          {rows} rows x {cols} cols of {grid.cell_size:g} m, origin {grid.origin}")
    _out(f"cells         {grid.n_free} free, {grid.n_occupied} occupied, {grid.n_unknown} unknown")
    _out(f"free regions  {regions}")
    g = cands.geometry
    _out(f"sensing       |Θ|={g.n_headings}, r={scenario.sensing.radius_m:g} m ({g.radius_cells:g} cells), "
         f"φ={scenario.sensing.fov_deg:g}°")
    _out(f"candidates    {cands.n}")
    _out(f"nnz(V)        {cands.nnz} ({cands.nnz / max(cands.n, 1):.1f} cells per candidate)")
    _out(f"load time     {t_grid:.3f} s")
    _out(f"build time    {cands.build_seconds:.3f} s")
    if grid_dir is not None:
        try:
            path = save_ros_map(grid, grid_dir, "grid")
        except OSError as exc:
            raise GasbenchError(f"cannot write the grid to --save-grid {grid_dir}: {exc.strerror or exc}") from None
        _out(f"grid saved    {path}")
    if target is not None:
        try:
            cands.to_npz(str(target))
        except OSError as exc:
            raise GasbenchError(f"cannot write {target}: {exc.strerror or exc}") from None
        _out(f"V saved       {target}")
    return 0


def _regions_line(scenario, n_cut: int, n: int, what: str) -> str:
    """The free-regions line: ``n`` 4-connected free regions and, if more than one, the
    ``n_cut`` free cells the robot cannot reach from ``what`` and what planning does with
    them (``map.unreachable``); see :meth:`Scenario.unreachable_cells`."""
    if n <= 1:
        return f"{n} (4-connected)"
    then = ("excluded from the plan" if scenario.map.unreachable == "exclude"
            else "planning refuses them: set map.unreachable: exclude or pass --exclude-unreachable")
    return f"{n} (4-connected); {n_cut} free cell(s) cannot be reached from {what}, {then}"


def _cover_options(args: argparse.Namespace) -> dict[str, object]:
    """The ``--planner-option`` options of ``--planner``, checked (call it before any work)."""
    return parse_planner_options(args.planner_options, [args.planner]).get(args.planner, {})


def _planning_result(args: argparse.Namespace, options: dict[str, object], scenario=None, problem=None):
    from gasbench.pipeline import check_time_limit, plan_scenario

    limit = check_time_limit(args.time_limit, "--time-limit")
    scenario = scenario or _scenario_from_args(args)
    return plan_scenario(scenario, planner=args.planner, tour=args.tour, time_limit=limit, problem=problem,
                         cover_options=options)


def _fresh_dir(path: Path, force: bool = False) -> Path:
    """Create an output folder; an existing non-empty one is an error unless ``force``."""
    if path.exists() and not path.is_dir():
        raise GasbenchError(f"output folder {path} is a file; choose another --out")
    if path.exists() and any(path.iterdir()) and not force:
        raise GasbenchError(f"output folder {path} exists and is not empty; pass --force or choose another --out")
    return writable_folder(path, "output folder")


def _print_plan_summary(res) -> None:
    p, cov, tour = res.plan, res.cover, res.tour
    g = res.problem.grid
    ts = res.problem.scenario.sensing.sensing_time
    _out(f"scenario        {p.scenario}  ({g.shape[0]} x {g.shape[1]} cells of {g.cell_size:g} m)")
    _out(f"free cells      {g.n_free}")
    _out(f"candidates      {res.problem.cands.n}  (nnz(V) = {res.problem.cands.nnz})")
    # what the bound is differs by planner; greedy's is only its approximation guarantee
    kind = {"conv-spp": "the first LP", "exact": "branch and bound",
            "greedy": "greedy's guarantee: objective / H(largest sector)"}.get(str(cov.planner), "none computed")
    if ts > 0:
        _out(f"lower bound     {cov.lower_bound / ts:.2f} configurations ({cov.lower_bound:.1f} s of sensing; "
             f"{kind})")
    else:  # sensing is free: every cover costs 0 s and the bound counts nothing
        _out(f"lower bound     {cov.lower_bound:.1f} s of sensing (sensing time 0; {kind})")
    _out(f"selected        {cov.n_selected} configuration{'' if cov.n_selected == 1 else 's'}  "
         f"[{cov.planner}, {cov.status}]")
    if p.planner_options:
        from gasbench.planners.zoo import options_text

        _out(f"planner options {options_text(p.planner_options)}")
    _out(f"objective       {cov.objective:.1f} s of sensing")
    _out(f"tour            {tour.cost:.1f} s travel  [{tour.method}{', optimal' if tour.optimal else ''}]")
    _out(f"mission time    {p.mission_time_s:.1f} s ({p.mission_time_s / 60:.1f} min)")
    stages = ", ".join(f"{k} {v:.3f}" for k, v in p.timings.items())
    _out(f"stage times [s] {stages}")
    _out(f"planning total  {sum(p.timings.values()):.3f} s")


@_command("plan")
def _cmd_plan(args: argparse.Namespace) -> int:
    options = _cover_options(args)
    out = _fresh_dir(Path(args.out), args.force) if args.out else None  # before the (maybe long) planning
    res = _planning_result(args, options)
    _print_plan_summary(res)
    if out is not None:  # matplotlib loads only for the figure
        import matplotlib

        matplotlib.use("Agg")
        from gasbench.grid import save_ros_map
        from gasbench.plots import plot_plan

        save_ros_map(res.problem.grid, out, "grid")
        plan = res.plan
        import dataclasses

        plan = dataclasses.replace(plan, grid={**plan.grid, "file": "grid.yaml"})
        plan.save(out / "plan.json")
        fig = plot_plan(res.problem.grid, plan, cands=res.problem.cands)
        fig.savefig(out / "plan.png", dpi=150)
        _out(f"wrote           {out / 'plan.json'}, plan.png, grid.yaml, grid.pgm")
    return 0


def _write_trials(trials, out: Path) -> None:
    """trials.csv holds only what the seed determines (identical across reruns); wall
    times go to timings.csv."""
    trials.drop(columns=["wall_time_s"]).to_csv(out / "trials.csv", index=False)
    trials[["seed", "wall_time_s"]].to_csv(out / "timings.csv", index=False)


@_command("run")
def _cmd_run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from gasbench.pipeline import load_problem

    _check_run_args(args)
    options = _cover_options(args)
    scenario = _scenario_from_args(args)
    n_trials = args.trials or scenario.trials.count
    first_seed = scenario.trials.seed if args.seed is None else args.seed
    seeds = list(range(first_seed, first_seed + n_trials))
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = _fresh_dir(Path(args.out) if args.out else Path("runs") / f"{scenario.name}-{stamp}", args.force)
    problem = load_problem(scenario)
    places = _leak_places(args, scenario, problem.grid, seeds)  # every trial's leaks, before planning
    res = _planning_result(args, options, scenario, problem)
    _print_plan_summary(res)
    plan = _save_run_plan(args, res, scenario, seeds, stamp, out)
    frames = _run_trials_saving_each(args, scenario, plan, res.problem, seeds, out)
    if frames is None:
        return 130  # interrupted; the finished trials are kept
    table = _save_run_results(frames, scenario, seeds, out)
    _out("")
    _out(f"Table I ({scenario.name}, {args.planner}, seeds {seeds[0]}..{seeds[-1]})")
    _out(table)
    _plot_run(frames, scenario, plan, res.problem, places, out)
    _print_run_stats(frames)
    _out(f"wrote {out}/: run.json plan.json grid.yaml trials.csv timings.csv configurations.csv sources.csv "
         f"table1.md trial_XX.png summary.png")
    return 0 if (frames.trials["status"] == "ok").all() else 1


def _check_run_args(args: argparse.Namespace) -> None:
    """``--trials``, ``--workers`` and ``--seed`` in range, before anything is loaded."""
    if args.trials is not None and args.trials < 1:
        raise GasbenchError(f"--trials must be >= 1, got {args.trials}")
    if args.workers < 1:
        raise GasbenchError(f"--workers must be >= 1, got {args.workers}")
    if args.seed is not None and args.seed < 0:
        raise GasbenchError(f"--seed must be >= 0, got {args.seed}")


def _leak_places(args: argparse.Namespace, scenario, grid, seeds: Sequence[int]):
    """The cells leaks are placed in (:func:`gasbench.evaluate.placement_cells`), after
    drawing every trial's leaks: pipes no leak can go on and trials that cannot place
    their leaks are warned of on stderr (those trials become failed rows); if no trial
    can, that is the error, naming the ``--set`` values that may be the cause."""
    from gasbench.evaluate import idle_pipes, placement_cells, unplaceable_trials

    for i in idle_pipes(scenario, grid):
        print(f"gasbench run: warning: {scenario.map.pipes}: pipes[{i}] has no point in a free cell beside a wall "
              "(off the map, or away from the walls); no leak is placed on it", file=sys.stderr)
    places = placement_cells(scenario, grid)
    unplaced = unplaceable_trials(scenario, grid, seeds, places)
    if unplaced:
        given = [k for k in ("gas.sources.count", "gas.sources.min_spacing_m", "gas.sources.placement")
                 if k in _parse_settings(getattr(args, "settings", []))]
        origin = f" ({', '.join(given)} from --set)" if given else ""
        first = next(iter(unplaced.values()))
        if len(unplaced) == len(seeds):
            raise GasbenchError(f"no trial can place its leaks: {first}{origin}")
        seeds_text = ", ".join(map(str, list(unplaced)[:8])) + (", ..." if len(unplaced) > 8 else "")
        print(f"gasbench run: warning: {len(unplaced)} of {len(seeds)} trials cannot place their leaks (seeds "
              f"{seeds_text}) and will be failed rows: {first}{origin}", file=sys.stderr)
    return places


def _save_run_plan(args: argparse.Namespace, res, scenario, seeds: Sequence[int], stamp: str, out: Path):
    """Write the run folder's grid.yaml + .pgm, plan.json (naming grid.yaml) and run.json
    (command line, resolved scenario, seeds, planner, versions, start time ``stamp``);
    returns the plan as saved."""
    import dataclasses
    import json

    from gasbench.grid import save_ros_map

    plan = dataclasses.replace(res.plan, grid={**res.plan.grid, "file": "grid.yaml"})
    save_ros_map(res.problem.grid, out, "grid")
    plan.save(out / "plan.json")
    (out / "run.json").write_text(json.dumps({
        "command": ["gasbench", *args.argv], "scenario": scenario.to_dict(), "seed": seeds[0], "trials": len(seeds),
        "planner": args.planner, "planner_options": plan.planner_options, "tour": args.tour,
        "workers": args.workers, "versions": package_versions(),
        "started": stamp,
    }, indent=1, default=str))
    return plan


def _run_trials_saving_each(args: argparse.Namespace, scenario, plan, problem, seeds: Sequence[int], out: Path):
    """Run the trials of ``seeds`` with a progress line, rewriting trials.csv and
    timings.csv as each one finishes; returns their frames, or None when interrupted
    (Ctrl-C), after keeping the finished trials' configurations.csv and sources.csv too."""
    from gasbench.evaluate import run_trials, trial_frames
    from gasbench.progress import Progress

    progress = Progress(len(seeds), "trials")
    rows: dict[int, dict] = {}
    parts: tuple[dict, dict] = ({}, {})  # configurations, sources

    def on_trial(row, conf, src) -> None:
        rows[int(row["seed"])] = row
        if conf is not None:
            parts[0][int(row["seed"])], parts[1][int(row["seed"])] = conf, src
        # partial runs keep what is done, in trial order whatever order the workers finish in
        _write_trials(trial_frames(seeds, rows, *parts).trials, out)
        progress.step(row["status"], f"(seed {row['seed']}: {row['status']})")

    try:
        return run_trials(scenario, plan, problem.grid, problem.cands, seeds,
                          planner=args.planner, workers=args.workers, on_trial=on_trial)
    except KeyboardInterrupt:
        kept = []
        done = trial_frames(seeds, rows, *parts)
        for frame, name in ((done.configurations, "configurations.csv"), (done.sources, "sources.csv")):
            if len(frame):
                frame.to_csv(out / name, index=False)
                kept.append(name)
        print(f"\ninterrupted: {len(rows)} finished trial(s) kept in {out / 'trials.csv'}"
              + "".join(f" and {name}" for name in kept), file=sys.stderr)
        return None


def _save_run_results(frames, scenario, seeds: Sequence[int], out: Path) -> str:
    """Write trials.csv, timings.csv, configurations.csv, sources.csv and table1.md of
    the finished run; returns Table I (markdown)."""
    from gasbench.evaluate import table1

    trials, confs, sources = frames
    _write_trials(trials, out)
    confs.to_csv(out / "configurations.csv", index=False)
    sources.to_csv(out / "sources.csv", index=False)
    table = table1(trials)
    (out / "table1.md").write_text(f"# Table I: {scenario.name}, {len(seeds)} trials, seed {seeds[0]}\n\n{table}\n")
    return table


def _plot_run(frames, scenario, plan, problem, places, out: Path) -> None:
    """Draw trial_XX.png of every trial that ran (XX its number in the run) and summary.png."""
    import matplotlib.pyplot as plt

    from gasbench.evaluate import draw_trial, gas_map, trial_rng
    from gasbench.plots import plot_summary, plot_trial

    trials, confs, sources = frames
    grid = problem.grid
    for t, (_, row) in enumerate(trials.iterrows(), start=1):
        if row["status"] != "ok":
            continue
        c = confs[confs["seed"] == row["seed"]]
        # the leaks as sources.csv has them (which were detected); their gas and the wind
        # are re-drawn from the trial's seed (cheap and exact)
        leaks = sources[sources["seed"] == row["seed"]].sort_values("source")
        setup = draw_trial(scenario, grid, int(row["seed"]), trial_rng(scenario, int(row["seed"])), places)
        fig = plot_trial(grid, plan, c.reset_index(drop=True), leaks[["x", "y"]].to_numpy(dtype=float),
                         title=f"trial {t} (seed {row['seed']}): {row['detected']}/{row['sources']} detected, "
                               f"{row['false_positives']} FP, {row['false_negatives']} FN",
                         gas=gas_map(scenario, grid, setup), wind=(setup.wind.direction, setup.wind.speed),
                         detected=leaks["detected"].to_numpy(dtype=bool), cands=problem.cands)
        fig.savefig(out / f"trial_{t:02d}.png", dpi=120)
        plt.close(fig)
    fig = plot_summary(trials, confs, scenario.sensor.threshold_ppm_m, sources)
    fig.savefig(out / "summary.png", dpi=130)
    plt.close(fig)


def _print_run_stats(frames) -> None:
    """The lines under Table I: the detection limit and the wall time per trial."""
    wall = frames.trials["wall_time_s"].astype(float)
    _out(_limit_line(frames.sources))
    _out(f"wall time per trial {wall.mean():.2f} s (min {wall.min():.2f}, max {wall.max():.2f})")


def _span(values, digits: int) -> str:
    """``lo-hi`` of ``values`` at ``digits`` decimals, or one number when they agree."""
    lo, hi = f"{values.min():.{digits}f}", f"{values.max():.{digits}f}"
    return lo if lo == hi else f"{lo}-{hi}"


def _limit_line(sources) -> str:
    """One line on the leaks too weak for the sensor (detection margin < 1)."""
    covered = sources[sources["covering"] > 0]
    weak = covered[covered["margin"] < 1]
    line = (f"detection limit: {len(weak)} of {len(covered)} covered leaks below it (no covering beam holds "
            f"threshold - background of their own gas)")
    some = weak[weak["margin"] > 0]
    if len(some):
        who = "they" if len(some) == len(weak) else str(len(some))
        line += f"; {who} would need {_span(1.0 / some['margin'], 1)}x their rate"
    if len(some) < len(weak):  # no rate would do: their gas never reaches a covering beam
        line += f"; {len(weak) - len(some)} put none of their gas on a covering beam"
    missed = covered[~covered["detected"].astype(bool)]
    if len(missed):
        line += (f"; undetected: {len(missed)}, of which {int((missed['margin'] < 1).sum())} below the limit "
                 f"(margins {_span(missed['margin'], 2)}, rates {_span(missed['rate_g_s'], 2)} g/s)")
    if len(covered):
        line += f"; median margin {covered['margin'].median():.1f}"
    return line


def _parse_sources(text: str, height: float, rate: float, grid):
    """``--sources "x,y[,rate];..."`` [m, g/s] as leaks at ``height`` [m] (of ``rate`` [g/s]
    where a leak gives none), each in a free cell of ``grid`` (random placement puts leaks
    nowhere else)."""
    from gasbench.errors import require_finite
    from gasbench.gas import Source

    out = []
    for part in text.split(";"):
        part = part.strip()
        if not part:
            continue
        values = part.split(",")
        try:
            if len(values) not in (2, 3):
                raise ValueError
            x, y, *q = (require_finite("--sources", v) for v in values)
        except (ValueError, GasbenchError):
            raise GasbenchError(f"--sources: '{part}' is not 'x,y' [m] or 'x,y,rate' [m, g/s]; e.g. --sources "
                                "\"3,4;10,2.5,0.2\" (--sources=-5,2 for a negative first coordinate)") from None
        if q and not q[0] > 0:
            raise GasbenchError(f"--sources: '{part}': the rate must be > 0 g/s")
        rate_i = q[0] if q else rate
        r, c = grid.world_to_cell(x, y)
        if not grid.contains(r, c):
            raise GasbenchError(f"--sources: ({x:g}, {y:g}) m is off the map, which spans {grid.span_text()}")
        if not grid.free[r, c]:
            what = "occupied (move it into the free cell beside the wall)" if grid.occupied[r, c] else "unknown"
            raise GasbenchError(f"--sources: ({x:g}, {y:g}) m is in cell (row {int(r)}, col {int(c)}), which is "
                                f"{what}; leaks go in free cells")
        out.append(Source(x, y, height, rate_i))
    if not out:
        raise GasbenchError("--sources: give at least one 'x,y' (leave --sources out for random leaks)")
    return out


@_command("simulate")
def _cmd_simulate(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from gasbench.evaluate import field_of
    from gasbench.pipeline import check_build_memory
    from gasbench.plan import Plan

    scenario = _scenario_from_args(args)
    plan = Plan.load(args.plan)
    grid = scenario.load_grid()
    _check_plan_fits(args.plan, plan, scenario, grid)
    check_build_memory(scenario, grid)  # scoring builds the candidates: refuse before the execution
    setup, rng = _simulated_trial(args, scenario, grid)
    field = field_of(scenario, grid, setup)
    out = _fresh_dir(Path(args.out or f"runs/{scenario.name}-simulate-{time.strftime('%Y%m%d-%H%M%S')}"),
                     args.force)
    t0 = time.perf_counter()
    ex = _execute_in_world(scenario, grid, plan, field, rng, out)
    ex.beams_frame().to_csv(out / "readings.csv", index=False)
    res = _score_simulation(scenario, plan, grid, setup, ex, t0, out)
    _plot_readings(scenario, grid, plan, setup, ex, out)
    _print_simulation(scenario, setup, ex, res)
    _out(f"wrote {out}/: configurations.csv sources.csv readings.csv readings.png world.png")
    return 0


def _check_plan_fits(where: str, plan, scenario, grid) -> None:
    """The plan (from ``--plan where``) was made on ``grid`` with the scenario's sensing
    and motion, or a :class:`GasbenchError` naming the first setting that differs."""
    if grid.fingerprint() != plan.grid.get("fingerprint"):
        raise GasbenchError(f"{where} was made on another grid than scenario {scenario.name}'s "
                            f"(fingerprint {plan.grid.get('fingerprint')} != {grid.fingerprint()})")
    se, mo, ps = scenario.sensing, scenario.motion, plan.sensing
    for key, mine, theirs in (("sensing.headings", se.headings, ps["n_headings"]),
                              ("sensing.radius_m", se.radius_m, ps["radius_m"]),
                              ("sensing.fov_deg", se.fov_deg, math.degrees(ps["fov_rad"])),
                              ("sensing time [s]", se.sensing_time, ps["sensing_time_s"]),
                              ("sensing.min_range_m", se.min_range_m, ps.get("min_range_m", 0.0)),
                              ("motion.move_time_s", mo.move_time_s, plan.motion["move_time_s"]),
                              ("motion.rotate_time_s", mo.rotate_time_s, plan.motion["rotate_time_s"])):
        if not math.isclose(mine, theirs, rel_tol=1e-9, abs_tol=1e-12):
            raise GasbenchError(f"{where} was planned with {key} = {theirs:g}, not {mine:g}: the robot executes "
                                "the plan's configurations; plan again with that setting to simulate it")


def _simulated_trial(args: argparse.Namespace, scenario, grid):
    """(setup, rng): trial ``--seed`` (its leaks, or those of ``--sources`` in the wind of
    that trial) and the trial's generator, which goes on to draw the readings' noise."""
    import dataclasses

    import numpy as np

    from gasbench.evaluate import TrialSetup, draw_trial, draw_wind, trial_rng

    rng = trial_rng(scenario, args.seed)
    if args.sources is None:
        return draw_trial(scenario, grid, args.seed, rng), rng
    rate = float(np.mean(scenario.gas.sources.rate_g_s))
    given = tuple(_parse_sources(args.sources, scenario.gas.sources.height_m, rate, grid))
    try:  # the wind of trial --seed, drawn after its leaks, so that both runs share it
        setup = dataclasses.replace(draw_trial(scenario, grid, args.seed, rng), sources=given)
    except GasbenchError:  # the scenario cannot place random leaks here: no such trial
        rng = trial_rng(scenario, args.seed)
        setup = TrialSetup(args.seed, given, *draw_wind(scenario, rng))
    return setup, rng


def _execute_in_world(scenario, grid, plan, field, rng, out: Path):
    """Execute ``plan`` once in the simulated world, in the gas ``field``; writes
    world.png (the robot at the plan's start) and returns the execution."""
    from gasbench.evaluate import sensor_of, sweep_options, world_of
    from gasbench.sim.execute import execute

    with world_of(scenario, grid) as world:
        ex = execute(plan, world, field, sensor_of(scenario), rng, **sweep_options(scenario))
        world.robot.set_pose(plan.start["x"], plan.start["y"], plan.start["yaw"])  # for the picture
        world.snapshot(out / "world.png", width=1024, height=None, view="oblique")
    return ex


def _score_simulation(scenario, plan, grid, setup, ex, started: float, out: Path):
    """Score the execution ``ex`` as ``gasbench run`` scores a trial (``started``: its
    :func:`time.perf_counter` start [s]); writes configurations.csv and sources.csv and
    returns the scored trial."""
    from gasbench.candidates import build_candidates
    from gasbench.evaluate import score_execution, trial_frames

    # which configurations cover a leak follows from the visible sets of the candidates
    # (the plan's sensing, checked by _check_plan_fits; their memory, before the execution)
    cands = build_candidates(grid, scenario.geometry(grid.cell_size))
    res = score_execution(scenario, plan, cands, grid, setup, ex, started=started)
    frames = trial_frames([setup.seed], {setup.seed: res.row}, {setup.seed: res.configurations},
                          {setup.seed: res.sources})
    frames.configurations.to_csv(out / "configurations.csv", index=False)
    frames.sources.to_csv(out / "sources.csv", index=False)
    return res


def _plot_readings(scenario, grid, plan, setup, ex, out: Path) -> None:
    """Draw readings.png: the execution's readings, the leaks and the wind."""
    import matplotlib.pyplot as plt
    import numpy as np

    from gasbench.plots import plot_execution

    src = np.array([[s.x, s.y] for s in setup.sources])
    fig = plot_execution(grid, ex, sources=src, title=f"{scenario.name}: {len(plan.steps)} sweeps, "
                         f"wind {setup.wind.speed:.2f} m/s towards {math.degrees(setup.wind.direction):.0f}°, "
                         f"class {setup.stability}", threshold=scenario.sensor.threshold_ppm_m)
    fig.savefig(out / "readings.png", dpi=130)
    plt.close(fig)


def _print_simulation(scenario, setup, ex, res) -> None:
    """One line per configuration (position [m], yaw [°], arrival [s], largest reading
    [ppm·m], whether it is positive), then the leaks, the wind and the score."""
    thr = scenario.sensor.threshold_ppm_m
    _out(f"{'step':>4} {'x [m]':>7} {'y [m]':>7} {'yaw [°]':>7} {'arrival [s]':>11} {'max [ppm·m]':>12}  positive")
    for _, r in ex.configurations.iterrows():
        _out(f"{int(r['step']) + 1:>4} {r['x']:7.2f} {r['y']:7.2f} {math.degrees(r['yaw']):7.0f} "
             f"{r['arrival_s']:11.1f} {r['max_reading']:12.0f}  {'yes' if r['max_reading'] > thr else ''}")
    _out("sources: " + "; ".join(f"({s.x:.2f}, {s.y:.2f}) {s.rate:.3f} g/s" for s in setup.sources))
    _out(f"wind: {setup.wind.speed:.2f} m/s towards {math.degrees(setup.wind.direction):.0f}° "
         f"(counter-clockwise from east), stability class {setup.stability}")
    _out(f"mission time {ex.mission_time_s:.1f} s; {int(ex.beams['step'].size)} beams; detected "
         f"{res.row['detected']} of {res.row['sources']} source(s), {res.row['false_positives']} false positive(s), "
         f"{res.row['false_negatives']} false negative(s)")


@_command("bench")
def _cmd_bench(args: argparse.Namespace) -> int:
    from gasbench.bench import BENCHMARKS, SIZED

    kwargs = {}
    if args.sizes is not None and args.name not in SIZED:
        raise GasbenchError(f"--sizes is for the benchmarks {', '.join(SIZED)}; '{args.name}' runs "
                            f"{'one 26 x 26 map size' if args.name == 'sweep' else 'the paper scenarios'}")
    if args.sizes is not None:  # an empty --sizes= is an error, not the whole default benchmark
        try:
            kwargs["sizes"] = [int(v) for v in args.sizes.split(",")]
        except ValueError:
            raise GasbenchError(f"--sizes must be whole numbers separated by commas, got {args.sizes!r}") from None
        if min(kwargs["sizes"]) < 1:
            raise GasbenchError(f"--sizes must be map sizes >= 1 cell, got {args.sizes!r}")
    csv = Path(args.csv or f"bench_{args.name}.csv")
    if csv.is_dir():  # checked before the benchmark runs
        raise GasbenchError(f"cannot write --csv {csv}: it is a folder")
    df = BENCHMARKS[args.name](**kwargs)
    _out(df.to_string(index=False))
    try:
        csv.parent.mkdir(parents=True, exist_ok=True)
        df.to_csv(csv, index=False)
    except OSError as exc:
        raise GasbenchError(f"cannot write --csv {csv}: {exc.strerror or exc}") from None
    _out(f"wrote {csv}")
    return 0


# -- parser ---------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gasbench",
        description="Plan and evaluate remote gas-leak inspection by a mobile robot with a TDLAS sensor "
                    "(Arain et al., ICRA 2015).",
    )
    from gasbench import __version__

    parser.add_argument("--version", action="version", version=f"gasbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    sub.add_parser("scenarios", help="list the scenarios with one-line descriptions")

    p = sub.add_parser("inspect", help="grid size, cell counts, candidates and nnz(V) of a scenario or map")
    _add_problem_args(p)
    p.add_argument("--save-grid", metavar="DIR", help="write the planning grid as DIR/grid.yaml + DIR/grid.pgm")
    p.add_argument("--save-visibility", metavar="FILE.npz",
                   help="write V and the candidate table (layout: gasbench.candidates.Candidates.to_npz)")

    from gasbench.planners.tour import TOUR_METHODS
    from gasbench.planners.zoo import planner_names

    p = sub.add_parser("plan", help="plan the configurations and the tour; write plan.json, plan.png, grid")
    _add_problem_args(p)
    _add_planner_args(p, planner_names(), TOUR_METHODS)
    p.add_argument("--out", metavar="DIR", help="write DIR/plan.json, DIR/plan.png, DIR/grid.yaml + .pgm")
    p.add_argument("--force", action="store_true", help="write into an existing non-empty folder")

    p = sub.add_parser("simulate", help="execute a saved plan once in the simulator; write readings.csv + figures")
    _add_problem_args(p)
    p.add_argument("--plan", required=True, metavar="PLAN.json",
                   help="a plan from `gasbench plan --out` or `gasbench run`: its plan.json, or the folder")
    p.add_argument("--sources", metavar="X,Y[,RATE];...",
                   help="leaks at these positions [m] in free cells, with these rates [g/s] (default: the middle of "
                        "gas.sources.rate_g_s), instead of random ones; write --sources=-5,2 when the first "
                        "coordinate is negative")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of wind, sources and noise (default 0)")
    p.add_argument("--out", metavar="DIR", help="output folder (default runs/<scenario>-simulate-<timestamp>)")
    p.add_argument("--force", action="store_true", help="write into an existing non-empty folder")

    p = sub.add_parser("run", help="plan once, run randomised leak trials in the simulator, print Table I")
    _add_problem_args(p)
    _add_planner_args(p, planner_names(), TOUR_METHODS)
    p.add_argument("--trials", type=int, metavar="N", help="number of trials (default: the scenario's)")
    p.add_argument("--seed", type=int, metavar="S",
                   help="seed of the first trial; trial i uses S+i (default: the scenario's trials.seed)")
    p.add_argument("--out", metavar="DIR", help="run folder (default runs/<scenario>-<timestamp>)")
    p.add_argument("--workers", type=int, default=1, metavar="K", help="worker processes (default 1)")
    p.add_argument("--force", action="store_true", help="write into an existing non-empty folder")

    from gasbench.bench import BENCHMARKS

    p = sub.add_parser("bench", help="run a benchmark, print its table and write CSV")
    p.add_argument("name", choices=sorted(BENCHMARKS), help="which benchmark")
    p.add_argument("--csv", metavar="FILE", help="where to write the table (default bench_NAME.csv)")
    import inspect

    from gasbench.bench import SIZED

    sizes = {name: inspect.signature(BENCHMARKS[name]).parameters["sizes"].default for name in SIZED}
    defaults = "; ".join(f"{name} " + ",".join(map(str, n)) for name, n in sizes.items())
    p.add_argument("--sizes", metavar="N,N,...", help=f"map sizes to run, for {' and '.join(SIZED)} "
                   f"(default: {defaults})")

    from gasbench.sweep import register_cli
    register_cli(sub, _COMMANDS)
    from gasbench.compare import register_cli
    register_cli(sub, _COMMANDS)
    return parser


def _reader_gone(stream: object) -> bool:
    """Whether ``stream`` is a pipe whose reader has gone (poll reports an error on it)."""
    import select

    try:
        poller = select.poll()
        poller.register(stream.fileno(), select.POLLOUT)  # type: ignore[attr-defined]
        return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poller.poll(0))
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        return False  # closed, or no real file (e.g. replaced by a test)


def _drop(stream: object) -> None:
    """Point ``stream``'s file descriptor at the null device, so that the interpreter's last
    flush of what is still buffered there cannot fail again."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, stream.fileno())  # type: ignore[attr-defined]
        finally:
            os.close(null)
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 1 some trials or sweep tasks failed
    (``run``, ``compare``, ``sweep``: their rows are written), 2 bad input, 130
    interrupted, 141 the reader of the output went away)."""
    try:
        return _main(argv)
    except BrokenPipeError:
        # the reader of stdout or stderr went away (`gasbench sweep ... --dry-run | head`):
        # stop quietly, as a Unix filter does.  Only those two streams are silenced; a
        # broken pipe anywhere else is a real error and goes on up.
        gone = [s for s in (sys.stdout, sys.stderr) if s is not None and _reader_gone(s)]
        if not gone:
            raise
        for stream in gone:
            _drop(stream)
        return 141  # 128 + SIGPIPE


def _flush() -> None:
    """Flush stdout and stderr now, inside main's ``try``, so that a reader gone away is
    caught there rather than at the interpreter's exit (a closed stream is None)."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit:  # --help, or a usage error: what argparse printed goes out here
        _flush()
        raise
    args.argv = argv
    if not args.command:
        parser.print_help()
        _flush()
        return 2
    import warnings

    warnings.simplefilter("default")
    warnings.formatwarning = lambda msg, cat, *a, **k: f"gasbench {args.command}: warning: {msg}\n"
    try:
        code = _COMMANDS[args.command](args)
        _flush()
        return code
    except GasbenchError as exc:
        print(f"gasbench {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError as exc:  # e.g. a map far too large for this machine
        print(f"gasbench {args.command}: error: out of memory ({str(exc) or 'no details'}); a smaller map, a coarser "
              "grid or a shorter sensing radius needs less", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gasbench {args.command}: interrupted", file=sys.stderr)
        return 130
