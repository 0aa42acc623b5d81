"""Every planner selectable by name: ``gasbench plan|run|sweep --planner NAME``.

A planner maps a :class:`~gasbench.pipeline.Problem` to a
:class:`~gasbench.planners.cover.Cover` (the configurations to visit); the tour stage
orders them.  The cover planners of :mod:`gasbench.planners.cover` are registered here
beside the online and practitioner baselines of :mod:`gasbench.planners.online`
(``next-best-smell``, ``lawnmower``, ``random``), so the CLI, sweeps, ``gasbench
compare`` and tests list the same options.

A planner of one's own is a function ``planner(problem, **options) -> Cover`` added with
:func:`register_planner`; :func:`select` (hence ``plan_scenario``, ``compare`` and the
sweeps) checks the cover it returns.  :func:`check_options` checks a planner's options
before any work: their names against :func:`planner_options` (a built-in planner's
documented options, a plug-in's keyword parameters; one taking ``**options`` takes any)
and, for the built-in planners, their values.  The CLI lists it once the module that registers
it is imported, e.g. from a script that then calls :func:`gasbench.cli.main`.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from gasbench.errors import GasbenchError, did_you_mean, file_not_found
from gasbench.planners.cover import Cover, CoverPlanner, plan_cover

if TYPE_CHECKING:
    from gasbench.pipeline import Problem

__all__ = ["ONLINE_PLANNERS", "PLANNERS", "check_cover", "check_option_names", "check_options", "planner",
           "options_text", "planner_names", "planner_options", "register_planner", "select"]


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
_BUILT_IN = frozenset(PLANNERS)
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
#: The planners that decide online, one configuration at a time, through the env.
ONLINE_PLANNERS = ("next-best-smell", "lawnmower", "random")


def planner_names() -> list[str]:
    """The names of every registered planner, built-in ones first."""
    return list(PLANNERS)


def register_planner(name: str, planner: Callable[..., Cover], *, replace: bool = False) -> None:
    """Make ``planner`` selectable as ``name`` (``--planner NAME``, ``plan_scenario(planner=NAME)``,
    ``compare``, sweep specs).

    Args:
        name: the planner's name: letters, digits, ``-``, ``_`` and ``.``, starting with
            a letter or digit.
        planner: ``planner(problem, **options) -> Cover``.  ``problem`` is a
            :class:`~gasbench.pipeline.Problem`: candidate ``c`` is column ``c`` of
            ``problem.cands.V`` (free cells x candidates) and pose-graph node ``c``, and
            ``problem.cost[c]`` its sensing time [s].  The options are those given to
            :func:`select` (``plan_scenario``'s ``cover_options``).  The cover's
            ``selected`` must be distinct integer candidate indices that together see
            every free cell; ``objective`` and ``lower_bound`` are in seconds of sensing
            (``lower_bound`` 0 when the planner proves none).  An optional visiting
            order goes in ``Cover.info["order"]`` (candidate indices), which the tour
            stage then starts from.  :func:`select` sets ``Cover.planner`` to ``name``.
        replace: allow replacing a planner already registered under ``name`` (the
            built-in ones cannot be replaced).

    ``run`` and ``compare`` plan in the calling process; a sweep's worker processes plan
    too, so register the planner at the top level of a module they import.  They import
    the main script again (they are spawned), so a script that registers the planner and
    then runs its work under ``if __name__ == "__main__":`` serves both.
    """
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise GasbenchError(f"planner name {name!r}: use letters, digits, '-', '_' and '.', starting with a "
                            "letter or digit")
    if not callable(planner):
        raise GasbenchError(f"planner {name!r}: {planner!r} is not callable; expected planner(problem, **options) "
                            "-> Cover")
    if name in _BUILT_IN:
        raise GasbenchError(f"planner {name!r} is built in and cannot be replaced; choose another name")
    if name in PLANNERS and not replace:
        raise GasbenchError(f"planner {name!r} is already registered; pass replace=True to replace it")
    PLANNERS[name] = planner


def check_cover(name: str, cover: object, problem: Problem) -> Cover:
    """The cover planner ``name`` returned, checked: a :class:`Cover` of distinct candidate
    indices that sees every free cell, its selection sorted and named after ``name`` (the
    plan, the trials and the tables then agree on who planned it)."""
    if not isinstance(cover, Cover):
        raise GasbenchError(f"planner {name!r} returned {type(cover).__name__}; expected a "
                            "gasbench.planners.cover.Cover")
    sel = np.asarray(cover.selected)
    n = problem.cands.n
    if sel.ndim != 1 or not (sel.size == 0 or np.issubdtype(sel.dtype, np.integer)):
        raise GasbenchError(f"planner {name!r}: Cover.selected must be a 1-d array of integer candidate indices, "
                            f"got shape {sel.shape} of {sel.dtype}")
    sel = sel.astype(np.int64)
    bad = sel[(sel < 0) | (sel >= n)]
    if bad.size:
        raise GasbenchError(f"planner {name!r}: Cover.selected holds {int(bad[0])}, which is no candidate index "
                            f"(0..{n - 1})")
    unique = np.unique(sel)
    if unique.size < sel.size:
        twice = sorted({int(c) for c in sel if (sel == c).sum() > 1})
        raise GasbenchError(f"planner {name!r}: Cover.selected lists candidate(s) {twice[:5]} more than once")
    missed = problem.cands.uncovered(unique)
    if missed.size:
        cells = problem.cands.cells[missed[:3]].tolist()
        where = ", ".join(f"(row {r}, col {c})" for r, c in cells)
        raise GasbenchError(f"planner {name!r}: its {unique.size} configuration(s) leave {missed.size} of "
                            f"{problem.cands.n_free} free cells unseen, e.g. {where}; a cover must see every free cell")
    if not np.array_equal(np.asarray(cover.selected), unique) or cover.planner != name:
        cover = dataclasses.replace(cover, selected=unique, planner=name)
    return cover


def planner(name: str) -> Callable[..., Cover]:
    """The planner called ``name``: a registered one, or a plug-in ``MODULE:FUNCTION``
    (an importable module, e.g. ``my_planners:widest_first``) or ``FILE.py:FUNCTION`` (a
    file, relative to the current folder), imported and registered under that name on
    first use.  A plug-in's name travels with sweep tasks and trials, so worker processes
    import it the same way.

    Raises:
        GasbenchError: an unknown name (with the registered ones), or a plug-in whose
            module, file or function cannot be found.
    """
    if name in PLANNERS:
        return PLANNERS[name]
    source, sep, attr = str(name).rpartition(":")
    if not sep or not source or not attr.isidentifier():
        raise GasbenchError(f"unknown planner '{name}'{did_you_mean(str(name), PLANNERS)}; allowed: "
                            f"{', '.join(PLANNERS)}, or a plug-in MODULE:FUNCTION or FILE.py:FUNCTION")
    module = _import_plugin(name, source)
    fn = getattr(module, attr, None)
    if not callable(fn):
        raise GasbenchError(f"planner '{name}': {source} has no function {attr!r}")
    PLANNERS[name] = fn
    return fn


def _import_plugin(name: str, source: str) -> Any:
    import importlib
    import importlib.util
    import sys
    from pathlib import Path

    if source.endswith(".py"):
        path = Path(source).resolve()
        if not path.is_file():
            raise file_not_found(path, f"planner '{name}'")
        key = "gasbench_plugin_" + re.sub(r"\W", "_", str(path))
        if key in sys.modules:
            return sys.modules[key]
        spec = importlib.util.spec_from_file_location(key, path)
        module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
        sys.modules[key] = module
        try:
            spec.loader.exec_module(module)  # type: ignore[union-attr]
        except Exception as exc:
            del sys.modules[key]
            raise GasbenchError(f"planner '{name}': {path} failed to import ({type(exc).__name__}: {exc})") from exc
        return module
    try:
        return importlib.import_module(source)
    except ImportError as exc:
        raise GasbenchError(f"planner '{name}': cannot import {source!r} ({exc}); put it on PYTHONPATH or give "
                            "FILE.py:FUNCTION") from None


def _built_in_options() -> dict[str, tuple[str, ...]]:
    from gasbench.planners import online
    from gasbench.planners.cover import COVER_PLANNERS, ConvSPPOptions

    out = {CoverPlanner.CONV_SPP.value: tuple(f.name for f in dataclasses.fields(ConvSPPOptions))}
    for key in (CoverPlanner.EXACT, CoverPlanner.GREEDY):
        out[key.value] = tuple(n for n in inspect.signature(COVER_PLANNERS[key]).parameters if n not in ("V", "cost"))
    return {**out, **online.OPTIONS}


def _signature_options(fn: Callable[..., Any]) -> tuple[str, ...] | None:
    """The keyword parameters of ``fn`` after its first (the problem); None when it takes
    ``**options`` or has no signature to read."""
    try:
        params = list(inspect.signature(fn).parameters.values())
    except (TypeError, ValueError):
        return None
    kinds = inspect.Parameter
    if any(p.kind is kinds.VAR_KEYWORD for p in params):
        return None
    if params and params[0].kind in (kinds.POSITIONAL_ONLY, kinds.POSITIONAL_OR_KEYWORD):
        params = params[1:]
    return tuple(p.name for p in params if p.kind in (kinds.POSITIONAL_OR_KEYWORD, kinds.KEYWORD_ONLY))


def planner_options(name: str) -> tuple[str, ...] | None:
    """The names of the options planner ``name`` takes: a built-in planner's documented
    ones (conv-SPP's :class:`~gasbench.planners.cover.ConvSPPOptions` fields, the exact
    solver's keyword arguments, ...), else the keyword parameters of its function; None
    when it takes any (a function with ``**options``)."""
    fn = planner(name)
    if name in _BUILT_IN:
        return _built_in_options()[name]
    return _signature_options(fn)


def check_option_names(name: str, keys: Any) -> None:
    """Refuse an option planner ``name`` does not take, naming the option, the planner
    and the options it takes (with a did-you-mean)."""
    allowed = planner_options(name)
    if allowed is None:
        return
    for key in keys:
        if key not in allowed:
            takes = f"it takes {', '.join(allowed)}" if allowed else "it takes no options"
            raise GasbenchError(f"planner '{name}': unknown option {str(key)!r}{did_you_mean(str(key), allowed)}; "
                                f"{takes}")


def check_options(name: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` of planner ``name`` as a dict, checked before any work: the names (see
    :func:`check_option_names`), then a built-in planner's values, with its own errors
    (e.g. ``conv-spp option max_iterations=0; allowed: an integer >= 1``).

    Raises:
        GasbenchError: an unknown planner, an option it does not take, or a bad value.
    """
    if not isinstance(options, Mapping):
        raise GasbenchError(f"planner '{name}': options must map option names to values, got {options!r}")
    opts = dict(options)
    check_option_names(name, opts)
    if name in ONLINE_PLANNERS:
        from gasbench.planners import online

        online.check_options(name, opts)
    elif name in _BUILT_IN:
        from gasbench.planners.cover import check_options as check_cover_options

        check_cover_options(name, opts)
    return opts


def options_text(options: Mapping[str, Any]) -> str:
    """A planner's options as one line, ``KEY=VALUE, ...`` with the keys sorted and the
    values as JSON (``plan.json``'s form: ``"highs-full"``, ``null``, ``Infinity``)."""
    import json

    return ", ".join(f"{k}={json.dumps(v, sort_keys=True)}" for k, v in sorted(options.items()))


def select(problem: Problem, name: str, **opts: Any) -> Cover:
    """Run planner ``name`` (see :func:`planner`) on ``problem`` with ``opts`` (checked
    first, see :func:`check_options`); the cover is checked (see :func:`register_planner`).

    Raises:
        GasbenchError: unknown planner or option, a bad option value, or a cover that is
            malformed or misses free cells.
    """
    check_options(name, opts)
    return check_cover(name, planner(name)(problem, **opts), problem)
