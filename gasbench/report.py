"""Sweep reports: the ledger as tidy tables, a grouped summary, and the sweep's figures.

``gasbench report DIR`` calls :func:`write_report`:

* ``results.csv``: one row per task; the swept parameters by dotted key, the metrics,
  the stage timings as ``time_<stage>_s``, status, error, duration, worker;
* ``trials.csv`` (run sweeps): one row per simulated trial, with its task's parameters;
* ``summary.csv``: tasks grouped by scenario, swept conditions and planner; a plan
  sweep's ``lower_bound`` is each planner's own (conv-SPP's first LP, exact's MIP bound,
  greedy's objective / H(max |T_c|), the baselines' 0), so compare planners against
  conv-SPP's or exact's;
* ``table1.md`` (run sweeps of at most 6 tasks): paper Table I of each task's trials,
  also printed in the report text;
* figures: plan sweeps draw paper Fig. 7(a) ``fig7a_configurations.png`` (configurations:
  LP lower bound, conv-SPP, exact, greedy vs map size) and Fig. 7(b) ``fig7b_time.png``
  (cover computation time, mean with min–max band, log axis); run sweeps draw detection
  rate, false positives and false negatives per trial against each swept parameter
  with more than one value, ``detection_<key>.png`` (the key's dots as ``_``).  Several
  scenarios are never pooled: Fig. 7 gets a panel per scenario, the detection figures a
  line per scenario and planner.

Replicates (``map.random.seed``, the trial seed, also when swept as ``trials.seed``) are
averaged over; every other swept key is a condition.  A swept ``null`` is a condition of
its own, shown as ``none``; ``·`` marks a key that the task's grid block does not sweep
(one-at-a-time blocks).  A planner option axis (``planner_options.conv-spp.patience``) is
a condition too: the other planners' tasks leave it unset (``·``, one summary row each),
and Fig. 7, with a panel per option value, draws them in every panel beside that planner.

``ok`` tasks enter the means, and so does a run task some of whose trials failed (status
``error``; its metrics are over the trials that finished): the summary counts the failed
trials in ``trials_failed``, and tasks without results (e.g. the plan failed) in
``failed``, as do the figure titles.  Figures are built on
:class:`matplotlib.figure.Figure` directly, so no backend is chosen here.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from gasbench.errors import GasbenchError
from gasbench.sweep import LEDGER_NAME, REPLICATE_KEYS, Ledger, option_axis

__all__ = ["Report", "condition_keys", "load_results", "load_trials", "plot_detection", "plot_fig7",
           "summarize", "write_report"]

_BASE_COLS = ["task_id", "sweep", "kind", "scenario", "planner", "seed", "n_trials", "status", "error",
              "duration_s", "worker", "attempts", "session", "finished"]
PLANNER_STYLE = {  # paper Fig. 7 legend order and colours
    "conv-spp": ("conv-SPP", "#1f77b4", "o"),
    "exact": ("exact (ILP)", "#2ca02c", "s"),
    "greedy": ("greedy", "#d62728", "^"),
}
LOWER_BOUND_STYLE = ("lower bound (LP)", "#7f7f7f", "")
#: Line widths and markers of Fig. 7: exact is drawn wide, hollow and beneath, so where
#: conv-SPP finds the optimum its line still shows on top of exact's.
_FIG7_LINE = {"exact": {"lw": 3.2, "ms": 7, "mfc": "none", "zorder": 2}}
_FIG7_LINE_DEFAULT = {"lw": 1.4, "ms": 4, "zorder": 3}
#: A swept ``null`` in the tables and figures ("null" and "None" would read back as NaN
#: with pandas' ``read_csv``).
NULL = "none"
#: A key the task's grid block does not sweep, in ``summary.csv``.
UNSET = "·"


def _scalar(v: Any) -> Any:
    """Lists/dicts (e.g. a wind-speed range) as compact JSON so they can be grouped; a
    swept ``None`` as :data:`NULL`, apart from NaN (the key not swept in the block)."""
    if v is None:
        return NULL
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def _ledger(directory: Path) -> Ledger:
    path = Path(directory) / LEDGER_NAME
    if not path.exists():
        raise GasbenchError(f"{directory}: no {LEDGER_NAME} (not a sweep folder; run `gasbench sweep SPEC --out "
                            f"{directory}` first)")
    return Ledger(path, readonly=True)


def _rows(led: Ledger, task_ids: Sequence[str] | None) -> tuple[list[dict[str, Any]], int | None]:
    """(the ledger's rows of ``task_ids``, how many others it holds).  ``task_ids`` are
    the sweep's latest spec's (meta ``task_ids``): a folder re-run with other settings
    (another grid, time limit or trial count) keeps the earlier rows, which would
    otherwise be pooled with the new ones under the new spec's conditions.  ``None`` (a
    ledger of an older gasbench) gives every row, and ``None`` for the others' count."""
    rows = led.rows()
    if task_ids is None:
        return rows, None
    ids = set(task_ids)
    kept = [r for r in rows if r["task_id"] in ids]
    return kept, len(rows) - len(kept)


def load_results(directory: str | Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    """(one row per task of the sweep's latest spec, the ledger's meta) of a sweep folder."""
    with _ledger(Path(directory)) as led:
        meta = {k: led.get_meta(k) for k in ("spec", "swept", "kind", "tasks", "versions", "created", "task_ids")}
        meta["sessions"] = led.sessions()
        rows, meta["left_out"] = _rows(led, meta["task_ids"])
    flat = []
    for r in rows:
        d = {k: r[k] for k in _BASE_COLS}
        d.update({k: _scalar(v) for k, v in r["params"].items()})
        d.update(r["metrics"])
        d.update({f"time_{k}": v for k, v in r["timings"].items()})
        flat.append(d)
    df = pd.DataFrame(flat)
    if df.empty:
        df = pd.DataFrame(columns=_BASE_COLS)
    df = _whole_numbers(df, rows)
    if meta.get("swept") is None:
        meta["swept"] = sorted({k for r in rows for k in r["params"]})
    return df, meta


def _whole_numbers(df: pd.DataFrame, rows: Sequence[dict[str, Any]]) -> pd.DataFrame:
    """``df`` with each swept parameter of ``rows`` whose values are all whole numbers as
    ``Int64``: rows that leave it unset (another grid block's, another planner's) would
    otherwise make it float (3.0 for patience 3, 500.0 for a 500 ppm·m threshold)."""
    for key in sorted({k for r in rows for k in r["params"]}):
        values = [r["params"][key] for r in rows if key in r["params"]]
        if (key in df.columns and df[key].isna().any()
                and all(isinstance(v, int) and not isinstance(v, bool) for v in values)):
            df[key] = df[key].astype("Int64")
    return df


def load_trials(directory: str | Path, task_ids: Sequence[str] | None = None) -> pd.DataFrame:
    """One row per trial of a run sweep, with the task id, planner and swept parameters:
    of the tasks ``task_ids`` (default: the ledger's latest spec's)."""
    with _ledger(Path(directory)) as led:
        rows, _ = _rows(led, led.get_meta("task_ids") if task_ids is None else task_ids)
    out = []
    for r in rows:
        for t in r["trials"] or []:
            out.append({"task_id": r["task_id"], **{k: _scalar(v) for k, v in r["params"].items()}, **t})
    return _whole_numbers(pd.DataFrame(out), [r for r in rows if r["trials"]])


def condition_keys(df: pd.DataFrame, swept: Sequence[str]) -> list[str]:
    """Swept keys that are conditions (not replicates) and present in ``df``."""
    return [k for k in swept if k not in REPLICATE_KEYS and k in df.columns]


def _has_results(df: pd.DataFrame) -> pd.Series:
    """Rows that enter means: ``ok`` tasks, and run tasks with status ``error`` because
    some (not all) of their trials failed; their metrics are over the trials that finished."""
    used = df["status"] == "ok"
    if "trials_ok" in df.columns:
        used |= (df["status"] == "error") & (pd.to_numeric(df["trials_ok"], errors="coerce") > 0)
    return used


def _trials_failed(df: pd.DataFrame) -> pd.Series:
    """Failed trials per row of a run sweep (0 where the task recorded no trial counts)."""
    if not {"trials", "trials_ok"} <= set(df.columns):
        return pd.Series(0, index=df.index)
    failed = pd.to_numeric(df["trials"], errors="coerce") - pd.to_numeric(df["trials_ok"], errors="coerce")
    return failed.fillna(0).astype(int)


def _group_keys(df: pd.DataFrame, swept: Sequence[str]) -> list[str]:
    keys = ["scenario"] if df["scenario"].nunique() > 1 else []
    return [*keys, *condition_keys(df, swept), "planner"]


def summarize(df: pd.DataFrame, swept: Sequence[str]) -> pd.DataFrame:
    """Tasks grouped by scenario (if several), swept conditions and planner.

    ``tasks`` counts every task of a group, ``failed`` those without results.  Plan sweeps:
    mean configurations, lower bound (each planner's own: conv-SPP's first LP, exact's
    proven bound, greedy's approximation guarantee objective / H), mission time, cover
    time (mean and max).  Run
    sweeps: summed trials that finished (``trials_ok``) and failed (``trials_failed``),
    sources / detections, detection rate, FP and FN per finished trial.
    """
    if df.empty:
        return pd.DataFrame()
    keys = _group_keys(df, swept)
    work = df.copy()
    for k in keys:  # NaN keys (one-at-a-time blocks) must still group
        work[k] = work[k].astype(object).where(work[k].notna(), UNSET)
    used = _has_results(work)
    work["_failed"] = (~used).astype(int)
    work["_trials_failed"] = _trials_failed(work)
    g = work.groupby(keys, sort=True, dropna=False)
    out = pd.DataFrame({"tasks": g.size(), "failed": g["_failed"].sum()})
    good = work[used].groupby(keys, sort=True, dropna=False)
    kind = str(df["kind"].iloc[0])
    if kind == "plan":
        for col, agg, name in (("configurations", "mean", "configurations"),
                               ("lower_bound_configurations", "mean", "lower_bound"),
                               ("mission_time_s", "mean", "mission_time_s"),
                               ("time_cover_s", "mean", "cover_s_mean"),
                               ("time_cover_s", "max", "cover_s_max")):
            if col in work.columns:
                out[name] = getattr(good[col], agg)()
        if "cover_status" in work.columns:
            out["time_limited"] = good["cover_status"].apply(lambda s: int((s == "time_limit").sum()))
    else:
        for col in ("trials_ok", "sources", "detected", "false_positives", "false_negatives", "below_limit"):
            if col in work.columns:
                out[col] = good[col].sum()
        if "trials_ok" in out.columns:  # over every task: a task whose trials all failed counts them too
            out.insert(out.columns.get_loc("trials_ok") + 1, "trials_failed", g["_trials_failed"].sum())
        if {"sources", "detected"} <= set(out.columns):
            out["detection_rate"] = out["detected"] / out["sources"].replace(0, np.nan)
            out["fp_per_trial"] = out["false_positives"] / out["trials_ok"].replace(0, np.nan)
            out["fn_per_trial"] = out["false_negatives"] / out["trials_ok"].replace(0, np.nan)
        if "run_mission_time_s" in work.columns:
            out["mission_time_s"] = good["run_mission_time_s"].mean()
    return out.reset_index()


# -- figures --------------------------------------------------------------------------

def _is_numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in values)


def _panels(df: pd.DataFrame, keys: Sequence[str]) -> list[tuple[str, pd.DataFrame]]:
    """(title, rows) per combination of the panel keys."""
    if not keys:
        return [("", df)]
    out = []
    for combo, sub in df.groupby(list(keys), sort=True, dropna=False):
        combo = combo if isinstance(combo, tuple) else (combo,)
        title = ", ".join(_label(k, v) for k, v in zip(keys, combo, strict=True))
        out.append((title, sub))
    return out


_SHORT = {"sensing.radius_m": "r", "sensing.fov_deg": "φ [°]", "map.random.n": "map size N",
          "sensor.threshold_ppm_m": "threshold [ppm·m]", "sensor.noise_std_ppm_m": "noise σ [ppm·m]",
          "gas.wind.speed_m_s": "wind speed [m/s]"}


def _short(key: str) -> str:
    """A swept key as figures name it: ``r``, ``map size N``, ``conv-spp patience`` (an option axis)."""
    axis = option_axis(key)
    return f"{axis[0]} {axis[1]}" if axis else _SHORT.get(key, key)


def _label(key: str, value: Any) -> str:
    """``r = 15``, ``φ = 90°``, ``key = value``: a panel title part; a key its block leaves
    unset (NaN, <NA>) as :data:`UNSET`, as in the summary."""
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    if (number and np.isnan(value)) or value is pd.NA:
        return f"{_short(key)} = {UNSET}"
    if key == "sensing.fov_deg" and number:
        return f"φ = {value:g}°"
    return f"{_short(key)} = {f'{value:g}' if number else value}"


def _plan_axis(df: pd.DataFrame, ax: Axes, x: str, metric: str, log: bool = False) -> None:
    ok = df[_has_results(df)]
    if ok.empty or metric not in ok:  # every task failed: an empty panel (its title says so)
        ax.set_xlabel(_short(x))
        return
    if metric == "configurations" and "lower_bound_configurations" in ok:
        src = "conv-spp" if (ok["planner"] == "conv-spp").any() else "exact"
        lb = ok[ok["planner"] == src].groupby(x)["lower_bound_configurations"].mean()
        if len(lb):
            label, color, _ = LOWER_BOUND_STYLE
            ax.plot(lb.index, lb.to_numpy(), color=color, ls="--", lw=1.5,
                    label=label if src == "conv-spp" else "lower bound (MIP)")
    for planner in [p for p in PLANNER_STYLE if p in set(ok["planner"])] + \
                   sorted(set(ok["planner"]) - set(PLANNER_STYLE)):
        rows = ok[ok["planner"] == planner]
        label, color, marker = PLANNER_STYLE.get(planner, (planner, None, "x"))
        g = rows.groupby(x)[metric]
        mean, lo, hi = g.mean(), g.min(), g.max()
        line = ax.plot(mean.index, mean.to_numpy(), marker=marker, color=color, label=label,
                       **_FIG7_LINE.get(planner, _FIG7_LINE_DEFAULT))[0]
        if metric == "time_cover_s":
            ax.fill_between(mean.index, lo.to_numpy(), hi.to_numpy(), color=line.get_color(), alpha=0.18, lw=0)
    ax.set_xlabel(_short(x) + (" (N × N cells)" if x == "map.random.n" else ""))
    xs = ok[x].dropna().to_numpy(dtype=float)
    if xs.size and np.all(xs == np.round(xs)):  # whole sizes or counts: no tick at 4.5 cells
        ax.xaxis.set_major_locator(MaxNLocator(integer=True, min_n_ticks=1))  # one size: one tick
    if log:
        ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3, lw=0.5)


def plot_fig7(df: pd.DataFrame, x: str, panel_keys: Sequence[str], metric: str = "configurations") -> Figure:
    """Paper Fig. 7: ``configurations`` (a) or ``time_cover_s`` (b, log axis, min–max band)
    against ``x``, one panel per combination of ``panel_keys`` (e.g. r and φ) and, when
    ``df`` holds several, per scenario."""
    if "scenario" in df.columns and df["scenario"].nunique() > 1 and "scenario" not in panel_keys:
        panel_keys = ["scenario", *panel_keys]
    panels = _panels(df, panel_keys)
    ncols = min(2, len(panels))
    nrows = math.ceil(len(panels) / ncols)
    fig = Figure(figsize=(5.2 * ncols, 3.6 * nrows + 0.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    for ax, (title, sub) in zip(axes, panels, strict=False):
        _plan_axis(sub, ax, x, metric, log=metric != "configurations")
        failed = int((~_has_results(sub)).sum())
        notes = [f"{failed} task(s) failed"] if failed else []
        exact = sub[_has_results(sub) & (sub["planner"] == "exact")]
        if metric == "time_cover_s" and len(exact) and "cover_status" in exact:
            n_lim = int((exact["cover_status"] == "time_limit").sum())
            notes.append(f"exact: {n_lim}/{len(exact)} at time limit")
        ax.set_title(title + (f"  ({'; '.join(notes)})" if notes else ""), fontsize=10)
        ax.set_ylabel("sensing configurations" if metric == "configurations" else "cover computation time [s]")
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    if axes[0].get_legend_handles_labels()[0]:  # nothing to label when every task failed
        axes[0].legend(fontsize=8)
    n_maps = df.groupby([x, "planner", *panel_keys], dropna=False).size().max() if len(df) else 0
    fig.suptitle(("Fig. 7(a): number of sensing configurations" if metric == "configurations"
                  else "Fig. 7(b): computation time (mean, min–max band)") + f"\n{n_maps} map(s) per point",
                 fontsize=11)
    return fig


def _as_number(v: Any) -> Any:
    """A degenerate range ``"[a, a]"`` (e.g. a fixed wind speed) as the number ``a``."""
    if isinstance(v, str) and v.startswith("["):
        try:
            lo_hi = json.loads(v)
        except ValueError:
            return v
        if len(lo_hi) == 2 and _is_numeric(lo_hi) and lo_hi[0] == lo_hi[1]:
            return float(lo_hi[0])
    return v


def _scenarios(df: pd.DataFrame) -> list[Any]:
    """The scenarios of ``df`` in order (``[None]`` for a frame without the column)."""
    return sorted(set(df["scenario"])) if "scenario" in df.columns else [None]


def _order(combo: tuple) -> tuple:
    """Sort key of a tuple of condition values: numbers by value, then the rest by text."""
    return tuple((0, v, "") if _is_numeric([v]) else (1, 0, str(v)) for v in combo)


def _detection_axes(df: pd.DataFrame, key: str, axes: Sequence[Axes], others: Sequence[str] = ()) -> None:
    """One line per scenario, combination of the ``others`` condition keys, and planner
    (planner colours when that is all that varies; otherwise a colour per line, and the
    scenario and the other conditions in its label), so no two conditions are pooled."""
    ok = df[_has_results(df) & df[key].notna()].copy()
    mapped = ok[key].map(_as_number)
    if _is_numeric(mapped.tolist()):
        ok[key] = mapped
    values = list(dict.fromkeys(ok[key].tolist()))
    numeric = _is_numeric(values)
    scenarios = _scenarios(ok)
    for k in others:  # a key unset in this row's grid block is a condition of its own
        ok[k] = ok[k].astype(object).where(ok[k].notna(), UNSET)
    combos = sorted(set(ok[list(others)].itertuples(index=False, name=None)), key=_order) if others else [()]
    lines = [(sc, combo, p) for sc in scenarios for combo in combos for p in sorted(set(ok["planner"]))]
    for i, (scenario, combo, planner) in enumerate(lines):
        rows = ok[ok["planner"] == planner]
        if scenario is not None:
            rows = rows[rows["scenario"] == scenario]
        for k, v in zip(others, combo, strict=True):
            rows = rows[rows[k] == v]
        if rows.empty:
            continue
        cols = ["sources", "detected", "false_positives", "false_negatives", "trials_ok"]
        limit = "below_limit" in rows.columns and rows["below_limit"].notna().all()
        g = rows.groupby(key, sort=False)[cols + (["below_limit"] if limit else [])].sum()
        g = g.reindex(sorted(g.index) if numeric else [v for v in values if v in g.index])
        # categories sit at their place among every line's values, so lines with gaps still align
        xs = g.index.to_numpy(dtype=float) if numeric else np.array([values.index(v) for v in g.index], dtype=float)
        label, color, marker = PLANNER_STYLE.get(planner, (planner, None, "x"))
        if len(scenarios) > 1 or len(combos) > 1:
            parts = ([str(scenario)] if len(scenarios) > 1 else []) + [_label(k, v) for k, v in zip(others, combo,
                                                                                                      strict=True)]
            label, color = ", ".join([label, *parts]), f"C{i % 10}"
        trials = g["trials_ok"].replace(0, np.nan)
        for ax, ys in zip(axes, (g["detected"] / g["sources"].replace(0, np.nan), g["false_positives"] / trials,
                                 g["false_negatives"] / trials), strict=True):
            ax.plot(xs, ys.to_numpy(dtype=float), marker=marker, color=color, label=label)
        if limit:  # the share of leaks the sensor could detect on their own gas
            ceiling = 1.0 - g["below_limit"] / g["sources"].replace(0, np.nan)
            axes[0].plot(xs, ceiling.to_numpy(dtype=float), lw=8, alpha=0.25, color=color, zorder=1,
                         solid_capstyle="round", label=f"{label}: share of leaks detectable on their own gas")
    if not numeric:
        for ax in axes:
            ax.set_xticks(np.arange(len(values)), [str(v) for v in values], rotation=20, fontsize=8)
    for ax, name in zip(axes, ("detection rate", "false positives per trial", "false negatives per trial"),
                        strict=True):
        ax.set_xlabel(_short(key))
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3, lw=0.5)
    axes[0].set_ylim(-0.02, 1.02)


def plot_detection(df: pd.DataFrame, key: str, others: Sequence[str] = ()) -> Figure:
    """Detection rate, FP and FN per trial against one swept parameter (run sweeps); a
    line per planner, per combination of the ``others`` swept conditions and, when ``df``
    holds several, per scenario.  The title counts the finished trials per point (a
    point of one line), the failed trials and the tasks without results."""
    fig = Figure(figsize=(13, 3.6), layout="constrained")
    axes = fig.subplots(1, 3)
    _detection_axes(df, key, axes, others)
    if axes[0].get_legend_handles_labels()[0]:  # nothing to label when every task failed
        axes[0].legend(fontsize=8)
    sub = df[df[key].notna()]
    used = sub[_has_results(sub)]
    failed = int(len(sub) - len(used))
    trials_failed = int(_trials_failed(sub).sum())
    by = [k for k in ("scenario", key, *others, "planner") if k in used.columns]
    per_point = used.groupby(by, dropna=False)["trials_ok"].sum() if "trials_ok" in used else pd.Series(dtype=int)
    n = f"{int(per_point.min())}" if len(per_point) and per_point.min() == per_point.max() else \
        (f"{int(per_point.min())}–{int(per_point.max())}" if len(per_point) else "0")
    names = ", ".join(str(v) for v in dict.fromkeys(used["scenario"])) if "scenario" in used and len(used) else ""
    fig.suptitle((f"{names}: " if names else "") + f"detection against {_short(key)}, {n} trial(s) per point"
                 + (f", {trials_failed} trial(s) failed" if trials_failed else "")
                 + (f", {failed} task(s) failed" if failed else ""), fontsize=11)
    return fig


# -- the report -----------------------------------------------------------------------

def _fmt(v: float) -> str:
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.3g}"


@dataclasses.dataclass
class Report:
    """What :func:`write_report` produced."""

    text: str
    files: list[Path]
    results: pd.DataFrame
    summary: pd.DataFrame


def _wall_text(meta: dict[str, Any], df: pd.DataFrame) -> str:
    """Wall time of the sessions that ran the reported tasks, against their summed durations."""
    ran = set(pd.to_numeric(df["session"], errors="coerce").dropna().astype(int)) if len(df) else set()
    sessions = [s for s in meta.get("sessions") or [] if s.get("wall_s") is not None and s.get("id") in ran]
    wall = sum(float(s["wall_s"]) for s in sessions)
    busy = float(pd.to_numeric(df["duration_s"], errors="coerce").sum()) if len(df) else 0.0
    execs = sorted({str(s.get("executor")) for s in sessions})
    return (f"wall time {wall:.1f} s over {len(sessions)} session(s) [{'; '.join(execs)}]; "
            f"Σ task durations {busy:.1f} s")


def _save(files: list[Path], path: Path, write: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
    """``write(path, *args, **kwargs)`` and note ``path`` in ``files``; a path that cannot
    be written is a :class:`GasbenchError` naming it."""
    try:
        write(path, *args, **kwargs)
    except OSError as exc:
        raise GasbenchError(f"cannot write {path}: {exc.strerror or exc}; choose another --out") from None
    files.append(path)


def _options_text(options: dict[str, dict[str, Any]], swept: Sequence[str]) -> str:
    """``planner options: conv-spp max_iterations=20; swept: planner_options.conv-spp.patience``
    (the fixed options, then the option axes, which the summary has a column for), or ""."""
    from gasbench.planners.zoo import options_text

    parts = [f"{p} {options_text(o)}" for p, o in options.items()]
    axes = [k for k in swept if option_axis(k)]
    if axes:
        parts.append("swept: " + ", ".join(axes))
    return "planner options: " + "; ".join(parts) if parts else ""


def write_report(directory: str | Path, out: str | Path | None = None, figures: bool = True,
                 dpi: int = 110) -> Report:
    """Export CSV, summarise and draw the figures of a sweep folder (see module doc).

    Raises :class:`GasbenchError` for a folder without a ledger or with no finished task,
    and for an ``out`` folder that cannot be created or written.
    """
    directory = Path(directory)
    out = Path(out) if out is not None else directory
    df, meta = load_results(directory)
    if df.empty:
        raise GasbenchError(f"{directory}: the ledger holds no finished task yet")
    if out.exists() and not out.is_dir():
        raise GasbenchError(f"report folder {out} is a file; choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GasbenchError(f"cannot create the report folder {out}: {exc.strerror or exc}") from None
    swept = list(meta["swept"] or [])
    files: list[Path] = []
    _save(files, out / "results.csv", df.to_csv, index=False)
    summary = summarize(df, swept)
    _save(files, out / "summary.csv", summary.to_csv, index=False)
    kind = str(df["kind"].iloc[0])
    name = str(df["sweep"].iloc[0])
    counts = df["status"].value_counts().to_dict()
    lines = [f"sweep {name} ({kind}): {len(df)} of {meta.get('tasks') or '?'} task(s) recorded: "
             + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())),
             _wall_text(meta, df), ""]
    options = _options_text(((meta.get("spec") or {}).get("spec") or {}).get("planner_options") or {}, swept)
    if options:  # the latest spec's, hence those of every task reported
        lines[1:1] = [options]
    if meta.get("left_out"):
        lines[1:1] = [f"left out: {meta['left_out']} recorded task(s) of earlier specs of this sweep (another "
                      "grid, time limit, tour, trial count or planner options); they stay in the ledger, and "
                      "rerunning their spec into this folder reports them (nothing reruns)"]
    elif meta.get("left_out") is None:
        lines[1:1] = ["every recorded task is reported: this ledger (from an older gasbench) does not say which "
                      "belong to its latest spec; rerun that spec into the folder (nothing reruns) to find out"]
    with pd.option_context("display.width", 200, "display.max_columns", 30, "display.max_rows", 400,
                           "display.float_format", _fmt):
        lines.append(summary.to_string(index=False))
    bad = df[df["status"] != "ok"]
    if len(bad):
        kept = int(_has_results(bad).sum())
        lines += ["", f"failed tasks ({len(bad)}"
                  + (f"; {kept} kept in the summary with the trials that finished" if kept else "") + "):"]
        lines += [f"  {r.task_id} {r.planner} [{r.status}] {r.error}" for r in bad.head(10).itertuples()]
    conds = condition_keys(df, swept)
    if kind == "run":
        trials = load_trials(directory, task_ids=df["task_id"].tolist())
        if len(trials):
            _save(files, out / "trials.csv", trials.to_csv, index=False)
        if 0 < df["task_id"].nunique() <= 6 and len(trials):
            md = _table1_sections(df, trials, conds)
            _save(files, out / "table1.md", Path.write_text, "# Table I\n\n" + "\n".join(md))
            lines += ["", *md]
    if figures:
        _save_figures(files, out, df, kind, conds, dpi)
    return Report("\n".join(lines), files, df, summary)


def _table1_sections(df: pd.DataFrame, trials: pd.DataFrame, conds: Sequence[str]) -> list[str]:
    """One markdown section per task of ``trials``: a heading naming its scenario, planner,
    swept conditions and trial seeds, then its paper Table I."""
    from gasbench.evaluate import table1

    md = []
    for tid, sub in trials.groupby("task_id", sort=False):
        row = df[df["task_id"] == tid].iloc[0]
        params = [_label(k, row[k]) for k in conds if pd.notna(row[k])]
        md.append(f"## {', '.join([row['scenario'], row['planner'], *params])}, seeds {int(row['seed'])}.."
                  f"{int(row['seed']) + int(row['n_trials']) - 1}\n\n{table1(sub.reset_index(drop=True))}\n")
    return md


def _share_other_planners(df: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    """``df`` with the rows of the other planners of each planner option axis in ``keys``
    (which leave the axis unset) repeated under each of its values, so that every panel of
    an option value shows them beside that planner (e.g. greedy beside conv-SPP at each
    patience)."""
    for key in keys:
        axis = option_axis(key)
        values = list(dict.fromkeys(df[key].dropna())) if axis else []
        other = df[key].isna() & (df["planner"] != (axis or ("",))[0])
        if values and other.any():
            df = pd.concat([df[~other], *(df[other].assign(**{key: v}) for v in values)], ignore_index=True)
    return df


def _save_figures(files: list[Path], out: Path, df: pd.DataFrame, kind: str, conds: Sequence[str],
                  dpi: int) -> None:
    """Plan sweeps: Fig. 7(a) and (b) against the map size (else the first numeric
    condition that varies); run sweeps: a detection figure per condition that varies."""
    if kind == "plan":
        x = "map.random.n" if "map.random.n" in conds else next(
            (k for k in conds if df[k].nunique() > 1 and _is_numeric(df[k].dropna().tolist())), None)
        if x is not None:
            # a one-at-a-time grid leaves x unset outside its block: plot x's block,
            # panelled by the keys that are set there
            sub = df[df[x].notna()]
            panel_keys = [k for k in conds if k != x and sub[k].notna().any()]
            sub = _share_other_planners(sub, panel_keys)
            for metric, fname in (("configurations", "fig7a_configurations.png"),
                                  ("time_cover_s", "fig7b_time.png")):
                _save(files, out / fname, plot_fig7(sub, x, panel_keys, metric).savefig, dpi=dpi)
        return
    for key in conds:
        if df[key].nunique() > 1:
            sub = df[df[key].notna()]
            others = [k for k in conds if k != key and sub[k].nunique(dropna=False) > 1]
            fname = f"detection_{key.replace('.', '_')}.png"
            _save(files, out / fname, plot_detection(df, key, others).savefig, dpi=dpi)
