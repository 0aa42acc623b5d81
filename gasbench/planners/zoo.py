"""Every planner selectable by name: ``gasbench plan|run|sweep --planner NAME``.

A planner maps a :class:`~gasbench.pipeline.Problem` to a
:class:`~gasbench.planners.cover.Cover` (the configurations to visit); the tour stage
orders them.  The cover planners of :mod:`gasbench.planners.cover` are registered here
beside the online and practitioner baselines of :mod:`gasbench.planners.online`
(``next-best-smell``, ``lawnmower``, ``random``), so the CLI, sweeps, ``gasbench
compare`` and tests list the same options.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from gasbench.errors import GasbenchError, did_you_mean
from gasbench.planners.cover import Cover, CoverPlanner, plan_cover

if TYPE_CHECKING:
    from gasbench.pipeline import Problem

__all__ = ["ONLINE_PLANNERS", "PLANNERS", "planner_names", "select"]


def _cover_planner(name: str) -> Callable[..., Cover]:
    def run(problem: Problem, **opts: Any) -> Cover:
        return plan_cover(problem.cands.V, problem.cost, name, **opts)

    run.__doc__ = f"The {name} cover planner on the problem's visibility matrix."
    return run


def _online_planner(name: str, function: str) -> Callable[..., Cover]:
    def run(problem: Problem, **opts: Any) -> Cover:
        from gasbench.planners import online  # imports gymnasium; only when used

        return getattr(online, function)(problem, **opts)

    run.__doc__ = f"The {name} baseline of :mod:`gasbench.planners.online`."
    return run


def _exact_warm(problem: Problem, **opts: Any) -> Cover:
    """The exact ILP, warm-started from conv-SPP (whose time is added to the cover's
    ``total`` and reported as ``warm_start`` [s])."""
    if "warm_start" in opts:
        return plan_cover(problem.cands.V, problem.cost, CoverPlanner.EXACT, **opts)
    cs = plan_cover(problem.cands.V, problem.cost, CoverPlanner.CONV_SPP)
    cover = plan_cover(problem.cands.V, problem.cost, CoverPlanner.EXACT, warm_start=cs.selected, **opts)
    warm = float(cs.timings["total"])
    timings = {**cover.timings, "warm_start": warm, "total": float(cover.timings.get("total", 0.0)) + warm}
    return dataclasses.replace(cover, timings=timings)


PLANNERS: dict[str, Callable[..., Cover]] = {p.value: _cover_planner(p.value) for p in CoverPlanner}
PLANNERS[CoverPlanner.EXACT.value] = _exact_warm
PLANNERS.update({
    "next-best-smell": _online_planner("next-best-smell", "next_best_smell"),
    "lawnmower": _online_planner("lawnmower", "lawnmower"),
    "random": _online_planner("random", "random_cover"),
})
#: The planners that decide online, one configuration at a time, through the env.
ONLINE_PLANNERS = ("next-best-smell", "lawnmower", "random")


def planner_names() -> list[str]:
    return list(PLANNERS)


def select(problem: Problem, name: str, **opts: Any) -> Cover:
    """Run planner ``name`` on ``problem``."""
    if name not in PLANNERS:
        raise GasbenchError(f"unknown planner '{name}'{did_you_mean(name, PLANNERS)}; "
                            f"allowed: {', '.join(PLANNERS)}")
    return PLANNERS[name](problem, **opts)
