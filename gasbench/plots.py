"""Figures: plans (paper Fig. 9/11), executions and detections (Fig. 10/12), sweeps (Fig. 7).

Every function draws into a given :class:`matplotlib.axes.Axes` (or makes one) and
returns the Figure; none chooses a backend or shows a window.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.colors import ListedColormap, LogNorm, to_rgba
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle, Wedge
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

if TYPE_CHECKING:  # annotations only: no import cycle, and pandas / the simulator stay unloaded
    import pandas as pd
    from matplotlib.axis import Axis

    from gasbench.candidates import Candidates
    from gasbench.grid import OccupancyGrid
    from gasbench.plan import Plan
    from gasbench.sim.execute import Execution

__all__ = ["plot_grid", "plot_plan", "plot_execution", "plot_trial", "plot_summary", "new_axes"]

OCCUPIED = "#2b2b2b"
UNKNOWN = "#bdbdc7"
FREE = "#ffffff"
SECTOR = "#3b7dd8"
TOUR = "#e07b00"
SOURCE = "#d62728"
START = "#ffd000"
SEEN = "#d9e7fb"
FALSE_NEGATIVE = "#6a3d9a"
#: Hatch of the false positives' sectors in the trial figures.
FALSE_POSITIVE_HATCH = "//"
#: Methane [ppm] above ambient below which the trial figures leave a cell blank.
GAS_FLOOR_PPM = 5.0


#: Width a colour bar beside the map takes from it [inches] (bar, ticks and label).
SIDE_COLORBAR_IN = 2.0


#: Height a title above the map takes [inches].
TITLE_IN = 0.2


def new_axes(grid: OccupancyGrid, width: float = 10.0, side_colorbar: bool = False,
             titled: bool = False) -> tuple[plt.Figure, plt.Axes]:
    """A figure sized to the map's aspect ratio [inches], at most three widths tall (a long
    corridor is drawn narrower rather than as a metre-long figure).  With
    ``side_colorbar`` the map is sized to the width the bar leaves it, and the height
    holds a title too if ``titled``, so neither a square nor a long map is left with
    blank bands beside it (without the bar, the default height holds a title)."""
    rows, cols = grid.shape
    aspect = rows / max(cols, 1)
    map_width = width - (SIDE_COLORBAR_IN if side_colorbar else 0.0)
    height = map_width * aspect + 0.8 + (TITLE_IN if titled and side_colorbar else 0.0)
    # a Figure outside pyplot: callers own it, and nothing piles up in pyplot's registry
    fig = Figure(figsize=(width, min(max(2.5, height), 3 * width)), layout="constrained")
    ax = fig.subplots()
    return fig, ax


def plot_grid(grid: OccupancyGrid, ax: plt.Axes | None = None, seen: np.ndarray | None = None) -> plt.Figure:
    """The occupancy grid in world coordinates [m]; ``seen`` (rows, cols) bool shades cells."""
    if ax is None:
        _, ax = new_axes(grid)
    img = np.zeros(grid.shape, dtype=int)
    img[grid.unknown] = 1
    img[grid.occupied] = 2
    if seen is not None:
        img[seen & grid.free] = 3
    cmap = ListedColormap([FREE, UNKNOWN, OCCUPIED, SEEN])
    ax.imshow(img, origin="lower", extent=grid.extent, cmap=cmap, vmin=0, vmax=3, interpolation="nearest")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    return ax.figure


def _legend(ax: plt.Axes, handles: list[Any], below: bool) -> None:
    """Under the figure (one row; the figure is the function's own, with constrained
    layout) or, in a caller's figure, inside the axes."""
    if not handles:
        return
    if below:
        ax.figure.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8, frameon=False)
    else:
        ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.9)


def _cell_patches(grid: OccupancyGrid, cells: np.ndarray) -> list[Rectangle]:
    """A square per ``(row, col)`` of ``cells``, in world coordinates [m]."""
    x, y = grid.cell_to_world(cells[:, 0], cells[:, 1])
    h = grid.cell_size / 2
    return [Rectangle((cx - h, cy - h), grid.cell_size, grid.cell_size) for cx, cy in zip(x, y, strict=True)]


def _sector_patches(steps: Sequence[Any], radius: float) -> list[Wedge]:
    out = []
    for s in steps:
        fov = math.degrees(s.fov_rad)
        yaw = math.degrees(s.yaw)
        out.append(Wedge((s.x, s.y), radius, yaw - fov / 2, yaw + fov / 2))
    return out


def plot_plan(grid: OccupancyGrid, plan: Plan, ax: plt.Axes | None = None, cands: Candidates | None = None,
              numbers: bool = True, title: str | None = None) -> plt.Figure:
    """Map, every selected sector and the cells it sees, the tour and the visit order (Fig. 9).

    The legend goes under the map when the function makes the figure, and into the
    axes when ``ax`` is given (a caller's figure may hold other panels)."""
    made = ax is None
    if ax is None:
        _, ax = new_axes(grid)
    seen = None
    if cands is not None:
        seen = np.zeros(grid.shape, dtype=bool)
        for s in plan.steps:
            rc = cands.cells[cands.seen_by(s.candidate)]
            seen[rc[:, 0], rc[:, 1]] = True
    plot_grid(grid, ax, seen=seen)
    radius = plan.sensing["radius_m"]
    wedges = PatchCollection(_sector_patches(plan.steps, radius), facecolor="none", edgecolor=SECTOR,
                             alpha=0.35, linewidth=0.6)
    ax.add_collection(wedges)
    # tour: the pose paths, start -> 1 -> ... -> n -> start
    pts = [(plan.start["row"], plan.start["col"])]
    for s in plan.steps:
        pts.extend((r, c) for r, c, _ in s.path)
    pts.extend((r, c) for r, c, _ in plan.return_path)
    rc = np.asarray(pts, dtype=float)
    x, y = grid.cell_to_world(rc[:, 0], rc[:, 1])
    ax.plot(x, y, color=TOUR, linewidth=1.4, alpha=0.9, zorder=3)
    ax.plot([plan.start["x"]], [plan.start["y"]], marker="*", color=START, mec="k", markersize=13, zorder=7)
    x0, x1, y0, y1 = grid.extent
    arrow = min(1.6, 0.08 * max(x1 - x0, y1 - y0))  # [m]: long enough to show past the number
    for s in plan.steps:
        ax.annotate("", xy=(s.x + arrow * math.cos(s.yaw), s.y + arrow * math.sin(s.yaw)), xytext=(s.x, s.y),
                    arrowprops={"arrowstyle": "-|>", "color": SECTOR, "lw": 1.2}, zorder=4)
    ax.set_xlim(grid.extent[0], grid.extent[1])
    ax.set_ylim(grid.extent[2], grid.extent[3])
    ax.set_title(title or (f"{plan.scenario}: {len(plan.steps)} configurations ({plan.planner}), "
                           f"mission {plan.mission_time_s / 60:.1f} min"))
    handles = [plt.Line2D([], [], color=TOUR, lw=1.4, label="tour"),
               plt.Line2D([], [], color=SECTOR, lw=1.2, marker=">", label="configuration (visit order, heading)"),
               Patch(fc="none", ec=SECTOR, alpha=0.6, label=f"sector (r = {radius:g} m)"),
               plt.Line2D([], [], marker="*", color=START, mec="k", ls="", markersize=11, label="start")]
    if seen is not None:
        handles.append(Patch(fc=SEEN, ec="none", label="cells seen"))
    _legend(ax, handles, below=made)
    if numbers:  # last: where a number may go depends on the axes' final size
        _visit_numbers(ax, plan.steps)
    return ax.figure


def _visit_numbers(ax: plt.Axes, steps: Sequence[Any], fontsize: float = 7.0) -> None:
    """The visit order: a numbered circle on each configuration. A circle that would
    overlap an earlier one, or run off the axes, goes beside its configuration instead
    (first behind its heading, where its arrow is not), joined to it by a thin line.

    The room is measured on the axes' size when this is called: a caller's figure that
    changes its layout afterwards can shrink the axes and close the gaps again."""
    texts = [ax.text(s.x, s.y, str(i), fontsize=fontsize, ha="center", va="center", zorder=6,
                     bbox={"boxstyle": "circle,pad=0.15", "fc": "white", "ec": SECTOR, "lw": 0.8})
             for i, s in enumerate(steps, start=1)]
    if not texts:
        return
    ax.figure.draw_without_rendering()  # lays the figure out: the axes' size, so points per metre
    data_to_px = ax.transData
    poses = data_to_px.transform(np.array([(s.x, s.y) for s in steps], dtype=float))  # [px]
    centres = poses.copy()  # of the circles, as placed [px]
    radius = np.array([0.5 * max(t.get_bbox_patch().get_window_extent().width,
                                 t.get_bbox_patch().get_window_extent().height) for t in texts])  # [px]
    box = ax.get_window_extent()
    gap = 1.0  # [px] between two circles
    placed: list[int] = []
    for i, (text, s) in enumerate(zip(texts, steps, strict=True)):
        r = radius[i]
        others = np.delete(poses, i, axis=0)
        behind = s.yaw + math.pi  # screen angles are the map's: equal aspect, y up
        offsets = [(0.0, 0.0)] + [
            (k * 2.2 * r * math.cos(behind + a), k * 2.2 * r * math.sin(behind + a))
            for k in range(1, 6) for a in (0.0, *(sign * j * math.pi / 6 for j in range(1, 7) for sign in (1, -1)))]
        best, best_room = None, -math.inf
        for dx, dy in offsets:
            c = poses[i] + (dx, dy)
            room = min((float(np.hypot(*(c - centres[j]))) - r - radius[j] - gap for j in placed),
                       default=math.inf)
            inside = box.x0 + r <= c[0] <= box.x1 - r and box.y0 + r <= c[1] <= box.y1 - r
            if (dx, dy) != (0.0, 0.0) and len(others):  # a moved circle leaves the other poses in view
                room = min(room, float(np.hypot(*(others - c).T).min()) - r)
            if room >= 0 and inside:
                best = c
                break
            if inside and room > best_room:
                best, best_room = c, room
        if best is None:  # nowhere inside the axes: keep it on its pose
            best = poses[i]
        at_number = data_to_px.inverted().transform(best)
        if not np.allclose(best, poses[i]):
            text.set_position(at_number)
            ax.plot([s.x, at_number[0]], [s.y, at_number[1]], color=SECTOR, lw=0.6, zorder=5)
        centres[i] = best
        placed.append(i)


def plot_execution(grid: OccupancyGrid, execution: Execution, ax: plt.Axes | None = None,
                   sources: np.ndarray | None = None, vmax: float | None = None,
                   title: str | None = None, threshold: float | None = None) -> plt.Figure:
    """Top view of an execution: every beam coloured by its reading [ppm·m] (the highest
    drawn last, on top), sources red.

    Args:
        sources: optional ``(n, 2+)`` source positions ``x, y`` [m].
        vmax: top of the colour scale [ppm·m]; default the 99.5th percentile of the
            readings (at least 1 ppm·m). Readings above it take the top colour, and the
            colour bar ends in an arrow.
        threshold: optional detection threshold [ppm·m], marked on the colour bar.
    """
    if ax is None:
        _, ax = new_axes(grid)
    plot_grid(grid, ax)
    beams = execution.beams
    order = np.argsort(beams["reading"], kind="stable")
    segs = np.stack([beams["origin"][order, :2], beams["end"][order, :2]], axis=1)
    reading = beams["reading"][order]
    if not vmax:
        vmax = max(float(np.nanpercentile(reading, 99.5)), 1.0) if np.isfinite(reading).any() else 1.0
        if threshold is not None:
            vmax = max(vmax, 1.05 * threshold)  # the scale always reaches the threshold
    lc = LineCollection(segs, array=reading, cmap="viridis", linewidths=0.5, alpha=0.7)
    lc.set_clim(0, vmax)
    ax.add_collection(lc)
    # readings above the scale are drawn in its top colour: the bar's arrow says there are some
    finite = reading[np.isfinite(reading)]
    above = bool(finite.size and finite.max() > vmax)
    cb = ax.figure.colorbar(lc, ax=ax, label="TDLAS reading [ppm·m]", location="bottom", shrink=0.5, aspect=40,
                            extend="max" if above else "neither")
    if threshold is not None and threshold <= vmax:  # a vmax given below it leaves the mark out
        cb.ax.axvline(threshold, color=SOURCE, lw=1.5)
        cb.ax.text(threshold, 1.15, f"threshold {threshold:g}", color=SOURCE, fontsize=8, ha="center",
                   va="bottom", transform=cb.ax.get_xaxis_transform())
    if sources is not None and len(sources):
        ax.scatter(sources[:, 0], sources[:, 1], s=60, color=SOURCE, edgecolor="k", zorder=6, label="sources")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlim(grid.extent[0], grid.extent[1])
    ax.set_ylim(grid.extent[2], grid.extent[3])
    if title:
        ax.set_title(title)
    return ax.figure


def _in_step_order(configurations: pd.DataFrame, steps: list) -> pd.DataFrame:
    """``configurations`` sorted by its ``step`` column, checked against the plan: one row
    per step, and each row's ``candidate`` the step's (a re-sorted or filtered frame
    would otherwise colour the wrong sectors without a word)."""
    if len(configurations) != len(steps):
        raise ValueError(f"configurations has {len(configurations)} rows; the plan has {len(steps)} steps")
    if "step" in configurations.columns:
        if sorted(configurations["step"].tolist()) != list(range(len(steps))):
            raise ValueError("configurations' step column must number the plan's steps 0.."
                             f"{len(steps) - 1} once each")
        configurations = configurations.sort_values("step", kind="stable")
    if "candidate" in configurations.columns:
        got = configurations["candidate"].to_numpy()
        want = np.array([st.candidate for st in steps])
        if not np.array_equal(got, want):
            k = int(np.flatnonzero(got != want)[0])
            raise ValueError(f"configurations' step {k} is candidate {got[k]}, the plan's step {k} is {want[k]}")
    return configurations


def plot_trial(grid: OccupancyGrid, plan: Plan, configurations: pd.DataFrame, sources: np.ndarray,
               ax: plt.Axes | None = None, title: str | None = None, gas: np.ndarray | None = None,
               wind: tuple[float, float] | None = None, detected: np.ndarray | None = None,
               cands: Candidates | None = None) -> plt.Figure:
    """Paper Fig. 10: positive configurations (green), false positives (orange, hatched),
    false negatives (purple dashed outline), sources in red; optionally the methane under them.

    Args:
        configurations: one row per plan step with boolean columns ``positive``,
            ``false_positive``, ``false_negative``.
        sources: ``(n, 2+)`` source positions ``x, y`` [m].
        gas: optional ``(rows, cols)`` methane above ambient [ppm] at the cell centres
            (e.g. :func:`gasbench.evaluate.gas_map`), drawn in blue on a log scale from
            ``GAS_FLOOR_PPM`` up, with a colour bar, in every cell but the occupied ones.
        wind: optional ``(direction [rad] the air moves towards, speed [m/s])``, drawn as
            an arrow in the lower left corner.
        detected: optional ``(n,)`` bool, whether each source was detected (the
            ``detected`` column of sources.csv); the missed ones are drawn as crosses.
        cands: optional, the plan's candidates: each configuration is then filled over
            the cells it sees, the sensing area Table I scores (a wall in the sector
            stops it), and its sector only outlined. Without them the whole sector is
            filled, so a leak behind a wall can lie inside a false positive's fill.

    The legend goes under the map when the function makes the figure, and into the
    axes when ``ax`` is given.
    """
    made = ax is None
    if ax is None:
        _, ax = new_axes(grid, side_colorbar=gas is not None, titled=bool(title))
    plot_grid(grid, ax)
    if gas is not None:
        gas = np.asarray(gas, dtype=float)
        if gas.shape != grid.shape:
            raise ValueError(f"gas must be one value per grid cell {grid.shape}, got {gas.shape}")
        top = max(float(gas.max()), GAS_FLOOR_PPM * 10.0)
        # not over obstacles: the gas passes trees, but drawn on them it hides where they stand
        shown = np.ma.masked_where((gas < GAS_FLOOR_PPM) | grid.occupied, gas)
        im = ax.imshow(shown, origin="lower", extent=grid.extent, cmap="Blues", alpha=0.75,
                       norm=LogNorm(GAS_FLOOR_PPM, top), interpolation="nearest", zorder=3)
        ax.figure.colorbar(im, ax=ax, shrink=0.8, pad=0.01, label="CH₄ above ambient\nat leak height [ppm]")
    if wind is not None:
        # an arrow centred in the lower left corner, with room for it in every direction
        direction, speed = wind
        x0, x1, y0, y1 = grid.extent
        length = min(0.08 * (x1 - x0), 0.25 * (y1 - y0))
        cx = x0 + 0.02 * (x1 - x0) + length / 2
        cy = y0 + 0.03 * (y1 - y0) + length / 2
        half = (0.5 * length * math.cos(direction), 0.5 * length * math.sin(direction))
        ax.annotate("", xy=(cx + half[0], cy + half[1]), xytext=(cx - half[0], cy - half[1]),
                    arrowprops=dict(arrowstyle="-|>", color="k", lw=1.5), zorder=7, annotation_clip=False)
        ax.text(cx, cy + 0.6 * length, f"wind {speed:.2f} m/s", fontsize=8, ha="center", va="bottom", zorder=7)
    radius = plan.sensing["radius_m"]
    steps = list(plan.steps)
    configurations = _in_step_order(configurations, steps)
    # false positives are hatched as well: green and orange fills are the same grey, and
    # nearly the same colour to a protanope
    kinds = [
        ("negative", ~configurations["positive"].to_numpy(), "#9e9e9e", 0.05, None),
        ("true positive", configurations["positive"].to_numpy() & ~configurations["false_positive"].to_numpy(),
         "#2ca02c", 0.30, None),
        ("false positive", configurations["false_positive"].to_numpy(), "#ff7f0e", 0.35, FALSE_POSITIVE_HATCH),
    ]
    handles = []
    for label, mask, color, alpha, hatch in kinds:
        sel = [s for s, m in zip(steps, mask, strict=True) if m]
        if not sel:
            continue
        edge = to_rgba(color, min(1.0, 3 * alpha))
        if cands is None:
            ax.add_collection(PatchCollection(_sector_patches(sel, radius), facecolor=to_rgba(color, 0.6 * alpha),
                                              edgecolor=edge, linewidth=1.0, label=label, hatch=hatch))
        else:
            ax.add_collection(PatchCollection(_sector_patches(sel, radius), facecolor="none", edgecolor=edge,
                                              linewidth=0.8, label=f"{label} sectors"))
            seen = np.unique(np.concatenate([cands.seen_by(s.candidate) for s in sel]))
            if hatch is None:  # one image: thousands of cell squares take a trial figure 0.2 s to draw
                rgba = np.zeros((*grid.shape, 4))
                rgba[cands.cells[seen, 0], cands.cells[seen, 1]] = to_rgba(color, 0.6 * alpha)
                ax.imshow(rgba, origin="lower", extent=grid.extent, interpolation="nearest", zorder=1,
                          label=label)
            else:  # the few false positives' cells as squares, which can carry the hatch
                cells = _cell_patches(grid, cands.cells[seen])
                ax.add_collection(PatchCollection(cells, facecolor=to_rgba(color, 0.6 * alpha), edgecolor=edge,
                                                  linewidth=0.0, label=label, hatch=hatch))
        handles.append(plt.Rectangle((0, 0), 1, 1, fc=to_rgba(color, min(1.0, alpha + 0.3)), ec=color, hatch=hatch,
                                     label=label))
    fn = configurations["false_negative"].to_numpy()
    sel = [s for s, m in zip(steps, fn, strict=True) if m]
    if sel:
        ax.add_collection(PatchCollection(_sector_patches(sel, radius), facecolor="none", edgecolor=FALSE_NEGATIVE,
                                          linewidth=1.6, linestyle="--"))
        handles.append(plt.Rectangle((0, 0), 1, 1, fc="none", ec=FALSE_NEGATIVE, ls="--", label="false negative"))
    if len(sources):
        if detected is None:
            ax.scatter(sources[:, 0], sources[:, 1], s=70, color=SOURCE, edgecolor="k", zorder=6)
            handles.append(plt.Line2D([], [], marker="o", color=SOURCE, mec="k", ls="", label="gas source"))
        else:
            hit = np.asarray(detected, dtype=bool)
            if hit.shape != (len(sources),):
                raise ValueError(f"detected must be one flag per source ({len(sources)}), got shape {hit.shape}")
            # a cross, not only another colour: the missed leak is what the reader looks for
            for which, marker, size, label in ((hit, "o", 70, "gas source, detected"),
                                               (~hit, "X", 110, "gas source, missed")):
                if which.any():
                    ax.scatter(sources[which, 0], sources[which, 1], s=size, marker=marker, color=SOURCE,
                               edgecolor="k", zorder=6, label=label)
                    handles.append(plt.Line2D([], [], marker=marker, color=SOURCE, mec="k", ls="", label=label,
                                              markersize=6 if marker == "o" else 8))
    _legend(ax, handles, below=made)
    ax.set_xlim(grid.extent[0], grid.extent[1])
    ax.set_ylim(grid.extent[2], grid.extent[3])
    if title:
        ax.set_title(title)
    if made and gas is not None:
        # constrained layout places the map before the colour bar's log labels have their
        # size; one layout pass here lets the figure's (single) draw place them all, else
        # the title of a field reaching 10² ppm ends up partly above the figure's top edge
        ax.figure.get_layout_engine().execute(ax.figure)
    return ax.figure


def plain_log_axis(axis: Axis) -> None:
    """A log axis labelled 1, 2, 5, 10, 20, ... in plain numbers, without minor labels."""
    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def _reading_histogram(ax: plt.Axes, configurations: pd.DataFrame, threshold: float) -> None:
    """Log-binned histogram of the configuration readings [ppm·m], by whether the
    configuration covers a source, with the ``threshold`` [ppm·m]."""
    r = configurations["max_reading"].to_numpy(dtype=float)
    cov = configurations["sources_covered"].to_numpy() > 0
    finite = np.isfinite(r)
    r, cov = r[finite], cov[finite]
    ax.set_title("readings of all configurations")
    ax.set_xlabel("configuration reading (max over sweep) [ppm·m]")
    ax.set_ylabel("configurations")
    if not r.size:
        ax.text(0.5, 0.5, "no finite reading", ha="center", va="center", transform=ax.transAxes)
        return
    lo, hi = max(r.min(), 1.0), max(r.max(), 10.0)
    if hi < 1.01 * lo:  # (nearly) equal readings: widen the range so the log bins increase
        lo, hi = lo / 2.0, hi * 2.0
    bins = np.logspace(np.log10(lo), np.log10(hi), 40)
    bins[0], bins[-1] = lo, hi  # exact ends: the round trip through log10 can drop r.min()/r.max()
    r = np.clip(r, lo, hi)  # readings under 1 ppm·m go into the first bin
    ax.hist([r[~cov], r[cov]], bins=bins, stacked=True, color=["#9e9e9e", "#d62728"],
            label=["covers no source", "covers a source"])
    ax.axvline(threshold, color="k", ls="--", lw=1, label=f"threshold {threshold:g} ppm·m")
    ax.set_xscale("log")
    plain_log_axis(ax.xaxis)
    ax.legend(fontsize=8)


def plot_summary(trials: pd.DataFrame, configurations: pd.DataFrame, threshold: float,
                 sources: pd.DataFrame | None = None) -> plt.Figure:
    """Run summary: per-trial sources / detections / FP / FN, the distribution of
    configuration readings split by whether a source was covered and, with ``sources``
    (:data:`gasbench.evaluate.SOURCE_COLUMNS`), each leak's detection margin against
    its rate [g/s].

    Args:
        trials: one row per trial (:data:`gasbench.evaluate.TRIAL_COLUMNS`).
        configurations: one row per trial and configuration
            (:data:`gasbench.evaluate.CONFIG_COLUMNS`); readings that are not finite are
            left out of the histogram.
        threshold: the sensor's detection threshold [ppm·m], drawn on the histogram.
    """
    panels = 3 if sources is not None and len(sources) else 2
    fig = Figure(figsize=(6 * panels, 4.2), layout="constrained")
    axes = fig.subplots(1, panels)
    a, b = axes[0], axes[1]
    ok = trials[trials["status"] == "ok"]
    number = np.flatnonzero((trials["status"] == "ok").to_numpy()) + 1  # as in Table I
    x = np.arange(len(ok))
    bars = [("detected", "#2ca02c", "detected"), ("false_positives", "#ff7f0e", "false positives"),
            ("false_negatives", FALSE_NEGATIVE, "false negatives")]
    w = 0.27
    for k, (key, color, label) in enumerate(bars):
        a.bar(x + (k - 1) * w, ok[key].to_numpy(dtype=float), w, color=color, label=label)
    # sources as a tick over each trial's group: a bar of its own would hide behind "detected"
    a.scatter(x, ok["sources"].to_numpy(dtype=float), marker="_", s=max(40.0, 4000.0 / max(len(ok), 1)),
              color="k", zorder=3, label="sources")
    counts = ok[["sources", *(key for key, _, _ in bars)]].to_numpy(dtype=float)
    a.set_ylim(0, 1.3 * float(np.nanmax(counts, initial=1.0)))  # room for the legend
    every = max(1, int(np.ceil(len(ok) / 20)))  # at most ~20 labels
    a.set_xticks(x[::every], [str(n) for n in number[::every]])
    a.set_xlabel("trial")
    a.set_ylabel("count")
    a.legend(fontsize=8, ncols=4, loc="upper center")
    a.set_title("per trial: sources, detections, FP, FN (Table I)")
    if len(configurations):
        _reading_histogram(b, configurations, threshold)
    if panels == 3:
        c = axes[2]
        src = sources[sources["covering"] > 0]
        hit = src["detected"].astype(bool).to_numpy()
        rate, margin = src["rate_g_s"].to_numpy(dtype=float), src["margin"].to_numpy(dtype=float)
        floor = 1e-2  # a log axis cannot show margin 0 (none of the leak's gas on a covering beam)
        if (margin < floor).any():
            c.axhline(floor, color="#9e9e9e", ls=":", lw=1, label=f"margin < {floor:g} drawn here")
        margin = np.maximum(margin, floor)
        c.scatter(rate[hit], margin[hit], s=18, color="#2ca02c", label=f"detected ({hit.sum()})")
        c.scatter(rate[~hit], margin[~hit], s=30, color="#d62728", marker="x", label=f"missed ({(~hit).sum()})")
        c.axhline(1.0, color="k", ls="--", lw=1, label="own gas alone reaches the threshold (margin 1)")
        c.set_yscale("log")
        plain_log_axis(c.yaxis)
        c.set_xlabel("leak rate [g/s]")
        c.set_ylabel("detection margin (own gas / (threshold - background))")
        c.legend(fontsize=8)
        c.set_title("covered leaks: how far above the sensor's limit")
    return fig
