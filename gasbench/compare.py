"""Compare planners on one scenario: same map, candidates, leaks, wind and seeds.

``gasbench compare SCENARIO [--planners ...] [--trials N]`` plans once per planner
(every planner of :data:`gasbench.planners.zoo.PLANNERS` is selectable), tours the
configurations the same way, executes each plan in the simulator on the same trial
seeds (so every planner meets the same leaks and wind) and writes one table:

planner × (configurations, mission time, planning time, coverage, detection rate,
false positives, false negatives)

plus a bar figure.  Definitions:

* **mission time** [s]: travel + sensing time of the toured plan, the return to the
  start included (:attr:`gasbench.plan.Plan.mission_time_s`);
* **online order** [s]: for the online planners, the mission time of their own
  visiting order (``Cover.info["online_mission_time_s"]``), before the tour re-orders it;
* **planning time** [s]: wall time of the cover and tour stages (the grid, candidates
  and pose graph are built once and shared, their time is not counted);
* **coverage**: fraction of free cells some selected configuration sees;
* **detection rate**: detected / placed sources over all trials; **false positives**
  and **false negatives**: totals over all trials (paper Table I definitions, see
  :mod:`gasbench.evaluate`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gasbench.errors import GasbenchError
from gasbench.scenario import Scenario

if TYPE_CHECKING:  # pandas loads where a table is made: the CLI starts without it
    import pandas as pd

__all__ = ["COMPARE_COLUMNS", "DEFAULT_PLANNERS", "Comparison", "compare", "comparison_markdown",
           "plot_comparison", "register_cli"]

#: Planners compared by default: conv-SPP and the baselines (``exact`` is opt-in: it
#: runs to its time limit on large maps).
DEFAULT_PLANNERS = ("conv-spp", "greedy", "next-best-smell", "lawnmower", "random")

COMPARE_COLUMNS = ["scenario", "planner", "status", "configurations", "mission_time_s", "online_mission_time_s",
                   "planning_time_s", "coverage", "trials", "sources", "detected", "detection_rate",
                   "false_positives", "false_negatives", "cover_status", "error"]


@dataclasses.dataclass(frozen=True, eq=False)
class Comparison:
    """The result of :func:`compare`.

    Attributes:
        scenario: scenario name.
        seeds: trial seeds, the same for every planner.
        table: one row per planner, columns :data:`COMPARE_COLUMNS`.
        trials: every trial row (:data:`gasbench.evaluate.TRIAL_COLUMNS`) of every planner.
        plans: planner name → :class:`~gasbench.plan.Plan` (planners that planned).
    """

    scenario: str
    seeds: tuple[int, ...]
    table: pd.DataFrame
    trials: pd.DataFrame
    plans: dict[str, Any]


def _check_planners(planners: Sequence[str]) -> list[str]:
    from gasbench.planners.zoo import planner

    names = [str(p) for p in planners]
    if not names:
        raise GasbenchError("give at least one planner")
    for name in names:
        planner(name)  # a registered planner or a plug-in that imports
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise GasbenchError(f"planner(s) listed twice: {', '.join(dup)}")
    return names


def _check_planner_options(names: Sequence[str], options: Mapping[str, Mapping[str, Any]] | None
                           ) -> dict[str, dict[str, Any]]:
    """Options per planner, each a planner of ``names`` and checked before any work."""
    from gasbench.errors import did_you_mean
    from gasbench.planners.zoo import check_options

    out = {}
    for name, opts in (options or {}).items():
        if name not in names:
            raise GasbenchError(f"planner_options: '{name}' is not compared{did_you_mean(str(name), names)}; "
                                f"the planners: {', '.join(names)}")
        out[name] = check_options(name, opts)
    return out


def compare(scenario: Scenario, planners: Sequence[str] = DEFAULT_PLANNERS, trials: int = 3,
            seed: int | None = None, tour: str = "improved", time_limit: float | None = 60.0, workers: int = 1,
            problem: Any = None, on_event: Callable[[str], None] | None = None,
            on_planner: Callable[[pd.DataFrame, pd.DataFrame], None] | None = None,
            planner_options: Mapping[str, Mapping[str, Any]] | None = None) -> Comparison:
    """Plan with every planner and run the same ``trials`` simulated trials on each plan.

    Args:
        scenario: the scenario (map, sensing, gas, sensor).
        planners: planner names (see :func:`gasbench.planners.zoo.planner_names`).
        trials: number of trials per planner (>= 1); seeds ``seed .. seed+trials-1``.
        seed: first trial seed (default: the scenario's ``trials.seed``).
        tour: tour method for every planner (``rnn``, ``improved``, ``exact``).
        time_limit: time limit [s] of the exact cover and exact tour solvers.
        workers: worker processes for the trials.
        problem: a prebuilt :class:`~gasbench.pipeline.Problem` of ``scenario``.
        on_event: called with a one-line progress message after each stage.
        on_planner: called after each planner with the table and the trial rows so far
            (for saving partial results).
        planner_options: options per planner name (e.g. ``{"conv-spp": {"max_iterations":
            20}}``), checked before any planning; each plan records its own.

    A planner that fails becomes a row with ``status = "error"`` and the message; the
    others go on.
    """
    import pandas as pd

    from gasbench.evaluate import run_trials, unplaceable_trials
    from gasbench.pipeline import check_time_limit, load_problem, plan_scenario

    names = _check_planners(planners)
    options = _check_planner_options(names, planner_options)
    check_time_limit(time_limit)
    if not isinstance(trials, (int, np.integer)) or trials < 1:
        raise GasbenchError(f"trials must be a whole number >= 1, got {trials!r}")
    if workers < 1:
        raise GasbenchError(f"workers must be >= 1, got {workers}")
    first = scenario.trials.seed if seed is None else int(seed)
    if first < 0:
        raise GasbenchError(f"the first trial seed must be >= 0, got {first}")
    seeds = tuple(range(first, first + int(trials)))
    say = on_event or (lambda _msg: None)
    problem = problem or load_problem(scenario)
    unplaced = unplaceable_trials(scenario, problem.grid, seeds)
    if len(unplaced) == len(seeds):  # before planning every planner for trials that cannot run
        raise GasbenchError(f"no trial can place its leaks: {next(iter(unplaced.values()))}")
    rows: list[dict[str, Any]] = []
    trial_frames: list[pd.DataFrame] = []
    plans: dict[str, Any] = {}
    def done() -> None:
        if on_planner is not None:
            on_planner(_table(rows), pd.concat(trial_frames, ignore_index=True) if trial_frames else pd.DataFrame())

    for name in names:
        row: dict[str, Any] = dict.fromkeys(COMPARE_COLUMNS, math.nan)
        row.update({"scenario": scenario.name, "planner": name, "error": ""})  # trials: once they ran
        try:
            t0 = time.perf_counter()
            res = plan_scenario(scenario, planner=name, tour=tour, time_limit=time_limit, problem=problem,
                                cover_options=options.get(name))
            planning = time.perf_counter() - t0
        except Exception as exc:  # a planner's bug must not take the others' results with it
            message = str(exc) if isinstance(exc, GasbenchError) else f"{type(exc).__name__}: {exc}"
            row.update({"status": "error", "error": message})
            rows.append(row)
            say(f"{name}: planning failed: {message}")
            done()
            continue
        plan = res.plan
        plans[name] = plan
        cands = problem.cands
        seen = cands.n_free - cands.uncovered(plan.candidates).size
        row.update({
            "configurations": len(plan.steps), "mission_time_s": plan.mission_time_s,
            "online_mission_time_s": res.cover.info.get("online_mission_time_s", math.nan),
            "planning_time_s": planning, "coverage": seen / cands.n_free if cands.n_free else 1.0,
            "cover_status": str(res.cover.status),
        })
        say(f"{name}: {len(plan.steps)} configurations, mission {plan.mission_time_s:.0f} s, "
            f"planned in {planning:.2f} s")
        tr = run_trials(scenario, plan, problem.grid, cands, list(seeds), planner=name, workers=workers).trials
        trial_frames.append(tr)
        ok = tr[tr["status"] == "ok"]
        n_src, n_det = int(ok["sources"].sum()), int(ok["detected"].sum())
        row.update({
            "trials": len(tr), "status": "ok" if len(ok) == len(tr) else f"{len(tr) - len(ok)} trial(s) failed",
            "sources": n_src, "detected": n_det, "detection_rate": n_det / n_src if n_src else math.nan,
            "false_positives": int(ok["false_positives"].sum()), "false_negatives": int(ok["false_negatives"].sum()),
        })
        if len(ok) < len(tr):
            row["error"] = "; ".join(tr.loc[tr["status"] != "ok", "error"].astype(str).unique())
        say(f"{name}: {len(ok)}/{len(tr)} trials, {n_det}/{n_src} sources detected")
        rows.append(row)
        done()
    all_trials = pd.concat(trial_frames, ignore_index=True) if trial_frames else pd.DataFrame()
    return Comparison(scenario.name, seeds, _table(rows), all_trials, plans)


def _table(rows: list[dict[str, Any]]) -> pd.DataFrame:
    import pandas as pd

    table = pd.DataFrame(rows, columns=COMPARE_COLUMNS)
    # counts stay whole numbers (a failed planner's missing ones are <NA>, not float NaN)
    counts = ["configurations", "trials", "sources", "detected", "false_positives", "false_negatives"]
    table[counts] = table[counts].astype("Int64")
    return table


def _fmt(value: Any, spec: str) -> str:
    """``value`` formatted by ``spec``, "–" for a missing one (None, NaN or <NA>)."""
    import pandas as pd

    if value is None or pd.isna(value):
        return "–"
    return format(value, spec)


def comparison_markdown(table: pd.DataFrame) -> str:
    """The comparison table as Markdown, one row per planner."""
    import pandas as pd

    head = ("| planner | configurations | mission time [s] | online order [s] | planning time [s] | coverage "
            "| detection rate | false positives | false negatives |")
    lines = [head, "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for _, r in table.iterrows():
        if r["status"] == "error":
            lines.append(f"| {r['planner']} | failed: {r['error']} | | | | | | | |")
            continue
        det = (f"{int(r['detected'])}/{int(r['sources'])} ({100 * r['detection_rate']:.0f}%)"
               if pd.notna(r["sources"]) and r["sources"] > 0 else "–")
        # an exact cover stopped at its time limit is an incumbent, not the optimum
        limited = " (time limit)" if r.get("cover_status") == "time_limit" else ""
        lines.append(
            f"| {r['planner']} | {int(r['configurations'])}{limited} | {_fmt(r['mission_time_s'], '.0f')} "
            f"| {_fmt(r['online_mission_time_s'], '.0f')} | {_fmt(r['planning_time_s'], '.2f')} "
            f"| {_fmt(100 * r['coverage'], '.1f')}% | {det} | {_fmt(r['false_positives'], 'd')} "
            f"| {_fmt(r['false_negatives'], 'd')} |"
        )
    return "\n".join(lines)


def _trials(n: int) -> str:
    return f"{n} trial{'' if n == 1 else 's'}"


def plot_comparison(table: pd.DataFrame, axes: Sequence[Any] | None = None, title: str | None = None) -> Any:
    """Bars per planner: configurations, mission time [min], planning time [s] (log),
    detection rate [%], false positives and negatives.  Returns the Figure.

    A cover stopped at its time limit (``cover_status`` "time_limit", the table's
    "(time limit)") has its configurations bar hatched and labelled "N*", with a legend
    saying it is an incumbent.

    Args:
        axes: five Axes to draw into (default: a new 1 x 5 figure).
    """
    from matplotlib.figure import Figure

    if axes is None:
        fig = Figure(figsize=(14, 3.0), layout="constrained")
        axes = fig.subplots(1, 5)
    axes = list(axes)
    if len(axes) != 5:
        raise GasbenchError(f"plot_comparison needs 5 axes, got {len(axes)}")
    fig = axes[0].figure
    t = table[table["status"] != "error"]
    names = t["planner"].tolist()
    x = np.arange(len(names))
    from gasbench.plots import FALSE_NEGATIVE, plain_log_axis
    from gasbench.report import PLANNER_STYLE

    # the offline planners in their Fig. 7 colours, the zoo's others grey
    colors = [PLANNER_STYLE[n][1] if n in PLANNER_STYLE else "#8c8c8c" for n in names]

    def labels(ax: Any, xs: Any, values: Any, fmt: str, lift: float = 1.0, marks: Sequence[str] | None = None,
               boxed: bool = False) -> None:
        box = {"boxstyle": "square,pad=0.1", "facecolor": "white", "edgecolor": "none"} if boxed else None
        for i, (xi, vi) in enumerate(zip(xs, values, strict=True)):
            if np.isfinite(vi):
                text = format(vi, fmt) + (marks[i] if marks is not None else "")
                ax.annotate(text, (xi, vi), xytext=(0, lift), textcoords="offset points", ha="center",
                            va="bottom", fontsize=7, bbox=box)

    def bars(ax: Any, values: Any, label: str, fmt: str, marks: Sequence[str] | None = None,
             boxed: bool = False) -> None:
        v = np.asarray(values, dtype=float)
        drawn = ax.bar(x, v, color=colors)
        for patch, mark in zip(drawn.patches, marks or [""] * len(x), strict=True):
            if mark:  # hatched, so the figure says what the table's "(time limit)" says
                patch.set_hatch("///")
                patch.set_edgecolor("k")
        labels(ax, x, v, fmt, marks=marks, boxed=boxed)
        ax.margins(y=0.15)  # room for the labels above the tallest bar
        ax.set_title(label, fontsize=9)
        ax.set_xticks(x, names, rotation=35, ha="right", fontsize=8)

    # an exact cover stopped at its time limit is an incumbent, not the optimum (the
    # table's "(time limit)"): its configurations bar is hatched and labelled "N*"
    limited = ["*" if s == "time_limit" else "" for s in
               (t["cover_status"] if "cover_status" in t else [None] * len(t))]
    bars(axes[0], t["configurations"], "configurations", ".0f", marks=limited)
    if any(limited):
        from matplotlib.patches import Patch

        axes[0].legend(handles=[Patch(facecolor="white", edgecolor="k", hatch="///",
                                      label="* stopped at its time limit\n  (an incumbent)")],
                       fontsize=7, loc="upper left")
        axes[0].margins(y=0.45)  # the note above the tallest bar and its label
    online = np.asarray(t["online_mission_time_s"], dtype=float) / 60.0
    if np.isfinite(online).any():  # behind the toured bar, as an outline: clear of its label
        axes[1].bar(x, online, facecolor="none", edgecolor="k", linestyle="--", linewidth=0.8,
                    label="in its own online order")
    # labels on white, where an online outline's top would cross them
    bars(axes[1], t["mission_time_s"] / 60.0, "mission time [min]", ".1f", boxed=True)
    if np.isfinite(online).any():
        axes[1].legend(fontsize=7, loc="upper left")
    # planning times span decades: markers on a log axis (bars there would start anywhere)
    plan_s = np.asarray(t["planning_time_s"], dtype=float)
    shown = np.where(np.isfinite(plan_s), np.maximum(plan_s, 1e-3), np.nan)  # a 0 s plan sits on the floor
    axes[2].scatter(x, shown, color=colors, s=40, zorder=3)
    labels(axes[2], x, shown, ".2g", lift=5.0)  # clear of the marker
    axes[2].set_yscale("log")
    plain_log_axis(axes[2].yaxis)
    finite = shown[np.isfinite(shown)]
    if len(finite):  # room for the labels above the top marker, and beside the outer ones
        axes[2].set_ylim(finite.min() / 1.6, finite.max() * 2.4)
    axes[2].set_xlim(-0.6, len(names) - 0.4)
    axes[2].set_title("planning time [s]", fontsize=9)
    axes[2].set_xticks(x, names, rotation=35, ha="right", fontsize=8)
    bars(axes[3], 100 * t["detection_rate"].astype(float), "detection rate [%]", ".0f")
    axes[3].set_ylim(0, 110)
    w = 0.38
    fp = np.asarray(t["false_positives"], dtype=float)
    fn = np.asarray(t["false_negatives"], dtype=float)
    axes[4].bar(x - w / 2, fp, w, color="#ff7f0e", label="false positives")
    axes[4].bar(x + w / 2, fn, w, color=FALSE_NEGATIVE, label="false negatives")
    labels(axes[4], x - w / 2, fp, ".0f")
    labels(axes[4], x + w / 2, fn, ".0f")  # a 0 shows as a number, not as a missing bar
    axes[4].margins(y=0.15)
    axes[4].set_title("false positives / negatives (total)", fontsize=9)
    axes[4].set_xticks(x, names, rotation=35, ha="right", fontsize=8)
    axes[4].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


# -- command line ---------------------------------------------------------------------------

def register_cli(sub: argparse._SubParsersAction, commands: dict[str, Callable[[argparse.Namespace], int]]) -> None:
    """Add ``gasbench compare`` to the CLI's subparsers and its handler to ``commands``."""
    from gasbench.cli import _add_problem_args, add_planner_option_arg
    from gasbench.planners.tour import TOUR_METHODS
    from gasbench.planners.zoo import planner_names

    p = sub.add_parser(
        "compare", help="plan with several planners, run the same trials on each, print one comparison table",
        description="Plan the scenario with each planner, run the same simulated leak trials on every plan "
                    "and write one table (configurations, mission time, planning time, coverage, detection "
                    "rate, false positives, false negatives) and a bar figure.",
    )
    _add_problem_args(p)
    p.add_argument("--planners", nargs="+", metavar="NAME",
                   help=f"planners to compare (space or comma separated; default {','.join(DEFAULT_PLANNERS)}); "
                        f"available: {', '.join(planner_names())}")
    add_planner_option_arg(p, several=True)
    p.add_argument("--trials", type=int, default=3, metavar="N", help="trials per planner (default 3)")
    p.add_argument("--seed", type=int, metavar="S", help="seed of the first trial (default: the scenario's)")
    p.add_argument("--tour", default="improved", choices=list(TOUR_METHODS), help="tour method (default improved)")
    p.add_argument("--time-limit", type=float, default=60.0, metavar="S",
                   help="time limit of exact solvers [s] (default 60)")
    p.add_argument("--workers", type=int, default=1, metavar="K", help="worker processes for the trials")
    p.add_argument("--out", metavar="DIR", help="output folder (default runs/compare-<scenario>-<timestamp>)")
    p.add_argument("--force", action="store_true", help="write into an existing non-empty folder")
    commands["compare"] = _cmd_compare


def _cmd_compare(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gasbench import package_versions
    from gasbench.cli import _fresh_dir, _out, _scenario_from_args, parse_planner_options

    planners = ([n for item in args.planners for n in item.split(",") if n] if args.planners
                else list(DEFAULT_PLANNERS))
    _check_planners(planners)
    options = parse_planner_options(args.planner_options, planners)
    from gasbench.errors import check_time_limit

    check_time_limit(args.time_limit, "--time-limit")
    for flag, value in (("--trials", args.trials), ("--workers", args.workers)):
        if value < 1:
            raise GasbenchError(f"{flag} must be >= 1, got {value}")
    if args.seed is not None and args.seed < 0:
        raise GasbenchError(f"--seed must be >= 0, got {args.seed}")
    scenario = _scenario_from_args(args)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = _fresh_dir(Path(args.out) if args.out else Path("runs") / f"compare-{scenario.name}-{stamp}", args.force)

    def progress(msg: str) -> None:
        print(f"compare: {msg}", file=sys.stderr, flush=True)

    def save(table: pd.DataFrame, trials: pd.DataFrame) -> None:  # partial results survive an interrupt
        table.to_csv(out / "comparison.csv", index=False)
        if len(trials):
            trials.drop(columns=["wall_time_s"]).to_csv(out / "trials.csv", index=False)

    try:
        result = compare(scenario, planners, trials=args.trials, seed=args.seed, tour=args.tour,
                         time_limit=args.time_limit, workers=args.workers, on_event=progress, on_planner=save,
                         planner_options=options)
    except KeyboardInterrupt:
        print(f"\ninterrupted: the planners finished so far are in {out / 'comparison.csv'} and trials.csv",
              file=sys.stderr)
        return 130
    md = comparison_markdown(result.table)
    seeds = result.seeds
    header = (f"# {scenario.name}: {len(planners)} planners, {_trials(len(seeds))} "
              f"(seeds {seeds[0]}..{seeds[-1]}), tour {args.tour}")
    (out / "comparison.md").write_text(f"{header}\n\n{md}\n")
    save(result.table, result.trials)
    (out / "run.json").write_text(json.dumps({
        "command": ["gasbench", *getattr(args, "argv", [])], "scenario": scenario.to_dict(), "seeds": list(seeds),
        "planners": planners, "planner_options": options, "tour": args.tour, "time_limit": args.time_limit,
        "versions": package_versions(),
        "started": stamp,
    }, indent=1, default=str))
    fig = plot_comparison(result.table, title=f"{scenario.name}: {_trials(len(seeds))} per planner")
    fig.savefig(out / "comparison.png", dpi=150)
    plt.close(fig)
    _out(f"Comparison ({scenario.name}, {_trials(len(seeds))}, seeds {seeds[0]}..{seeds[-1]})")
    _out(md)
    written = ["comparison.md", "comparison.csv", *(["trials.csv"] if len(result.trials) else []),
               "comparison.png", "run.json"]
    _out(f"wrote {out}/: {' '.join(written)}")
    return 0 if (result.table["status"] == "ok").all() else 1
