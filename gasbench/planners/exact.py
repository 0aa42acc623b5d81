"""Exact solution of the cover ILP (paper Eq. 1) with proven bounds.

    min  Σ_c t_c x_c   s.t.  V x >= 1,  x in {0, 1}^n

Pipeline (each step measured, see ``experiments/exact_experiments.py``):

1. **integer costs** — when all costs are integral multiples of one value q the
   problem is solved in units of q, so every bound can be rounded up (objective
   integrality); otherwise bounds are used as they are;
2. **reductions** — essential columns, row and column dominance
   (:func:`gasbench.planners.reduce.reduce_cover`); they keep the optimum;
3. **incumbent** — the warm start (mapped into the reduced problem, completed
   greedily where dominated columns were dropped) or the greedy cover, made
   irredundant (a column whose cells are all covered twice is dropped);
4. **LP bound** — the LP relaxation (given at most a fifth of the budget); if
   ``ceil(z_LP) >= U`` the incumbent is optimal and no branching is needed.  With an
   integral objective, LP reduced-cost fixing follows: a column whose reduced cost
   exceeds ``U - 1 - z_LP`` is in no strictly better cover and is dropped from the MIP
   (with unit costs reduced costs are at most 1, so this only bites when the gap is
   below two units);
5. **branch and bound** — HiGHS MIP on the reduced (and fixed) problem, warm-started
   with the incumbent, threads and random seed fixed, stopping as soon as the bound
   exceeds ``U - 1`` (integral objective) or the relative gap ``mip_gap``.

``optimal`` is set only when the proven bound (rounded up under integrality) reaches
the objective of a verified cover.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import time
from typing import Any

import numpy as np
import scipy.sparse as sp

from gasbench.errors import GasbenchError, InfeasibleError, check_time_limit
from gasbench.planners.greedy import greedy_core
from gasbench.planners.lp import cover_mip, highs, pass_cover_model, status_name
from gasbench.planners.reduce import Reduced, reduce_cover, visibility_matrix

__all__ = ["ExactResult", "check_solver_options", "check_warm_start", "integer_scale", "solve_exact"]

_TOL = 1e-6


@dataclasses.dataclass(frozen=True)
class ExactResult:
    """Result of :func:`solve_exact`.

    Attributes:
        selected: sorted candidate indices (int64) of a valid cover (empty if there is
            no cell to cover).
        objective: Σ cost of ``selected`` [cost units, e.g. s].
        bound: a proven lower bound on the optimum [cost units].
        optimal: whether ``objective`` is proven optimal (``bound >= objective``).
        status: ``optimal``, ``gap`` (stopped at ``mip_gap``), ``time_limit`` or
            ``empty`` (no cell to cover).
        info: figures: reduced sizes, fixings, LP bound, nodes, HiGHS status, seconds
            per phase [s] (``t_*`` keys).
    """

    selected: np.ndarray
    objective: float
    bound: float
    optimal: bool
    status: str
    info: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def gap(self) -> float:
        """Relative gap (objective − bound) / objective [-]."""
        return 0.0 if self.objective <= 0 else max(0.0, (self.objective - self.bound) / self.objective)


def integer_scale(cost: np.ndarray, max_units: float = 1e9) -> float | None:
    """A value q such that every cost is an integral multiple of q, or None.

    Tries q = min positive cost divided by 1, 2, ..., 1000 and the decimal steps
    10^-k; the scaled costs must stay below ``max_units``.
    """
    c = np.asarray(cost, dtype=float)
    pos = c[c > 0]
    if pos.size == 0:
        return 1.0
    lo = float(pos.min())
    tries = [lo / d for d in range(1, 1001)] + [10.0 ** -k for k in range(0, 7)]
    for q in tries:
        u = c / q
        # relative to the value, but never more than 1e-6 units: at 1e9 units a relative
        # tolerance would pass half a unit (float error there is ~1e-7)
        if u.max() < max_units and np.all(np.abs(u - np.round(u)) <= np.minimum(1e-9 * np.maximum(1.0, u), 1e-6)):
            return q
    return None


def _irredundant(AT: sp.csr_matrix, A: sp.csr_matrix, cost: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Drop selected columns whose cells are all covered by others (dearest first)."""
    x = x.copy()
    cnt = np.asarray(A @ x.astype(np.int64)).ravel()
    sel = np.flatnonzero(x)
    for j in sel[np.lexsort((-sel, -cost[sel]))]:
        rows = AT.indices[AT.indptr[j]:AT.indptr[j + 1]]
        if rows.size == 0 or cnt[rows].min() >= 2:
            x[j] = False
            cnt[rows] -= 1
    return x


def _start(red: Reduced, warm_start: np.ndarray | None) -> np.ndarray:
    """A cover of the reduced problem as a bool vector over its columns."""
    A = sp.csr_matrix(red.A)
    AT = sp.csr_matrix(red.A.T)
    x = np.zeros(A.shape[1], dtype=bool)
    if warm_start is not None:
        pos = np.full(int(max(red.cols.max(initial=0), np.max(warm_start, initial=0))) + 1, -1)
        pos[red.cols] = np.arange(red.cols.size)
        ws = np.asarray(warm_start, dtype=np.int64)
        ws = ws[(ws >= 0) & (ws < pos.size)]
        idx = pos[ws]
        x[idx[idx >= 0]] = True
    covered = np.asarray(A @ x.astype(np.int64)).ravel() > 0
    if not covered.all():
        x[greedy_core(AT, red.cost, covered.copy())] = True
    return _irredundant(AT, A, red.cost, x)


def _lp(A: sp.csc_matrix, cost: np.ndarray, time_limit: float) -> tuple[float, np.ndarray | None, str]:
    """LP relaxation: (objective, reduced costs, HiGHS status)."""
    h = highs(max(time_limit, 0.01))
    pass_cover_model(h, A, cost, integer=False)
    h.run()
    st = status_name(h)
    if st != "Optimal":
        return -math.inf, None, st
    return float(h.getInfo().objective_function_value), np.asarray(h.getSolution().col_dual), st


def _mip(A: sp.csc_matrix, cost: np.ndarray, start: np.ndarray, time_limit: float, mip_gap: float,
         abs_gap: float, threads: int) -> tuple[np.ndarray | None, float, str, int]:
    """HiGHS MIP: (selection mask or None, dual bound, status, nodes)."""
    x, _, bound, st, nodes = cover_mip(A, cost, time_limit, mip_gap, abs_gap, start=start, threads=threads)
    return (None if x is None else x > 0.5), bound, st, nodes


def check_solver_options(time_limit: float = 300.0, mip_gap: float = 0.0, threads: int = 1) -> None:
    """Refuse solver settings HiGHS would misread: a time limit [s] that is not finite and
    > 0 (NaN reads as none, a negative one stops at once), a gap outside [0, 1), and a
    thread count other than 1.  HiGHS keeps one thread scheduler per process, sized by
    its first run, and a later run asking for another count does nothing (status "Not
    Set"); every other HiGHS run of gasbench (this solver's LP bound first) uses 1, so
    with ``threads=2`` the MIP never ran and an incumbent was reported as stopped at the
    time limit (measured on random-12: 4 configurations in 0.06 s, where 3 are optimal).
    A time limit of None is refused too: the solver has no "no limit" (``--planner-option
    time_limit=null`` failed in the solver, after the problem was built)."""
    if time_limit is None:
        raise GasbenchError("time_limit must be a finite number of seconds > 0, got None")
    check_time_limit(time_limit)
    if isinstance(mip_gap, bool) or not (isinstance(mip_gap, numbers.Real) and 0 <= mip_gap < 1):
        raise GasbenchError(f"mip_gap must be a number in [0, 1), got {mip_gap!r}")
    if isinstance(threads, bool) or threads != 1:
        raise GasbenchError(f"threads must be 1, got {threads!r}: HiGHS runs with another thread count after "
                            "gasbench's one-thread runs in a process do nothing")


def check_warm_start(warm_start: Any, n: int | None = None) -> None:
    """Refuse a warm start that is not candidate indices: whole numbers >= 0 (and < ``n``,
    the number of candidates, when given), which would otherwise be truncated or dropped
    without a word.  None (no warm start) passes."""
    if warm_start is None:
        return
    ws = np.asarray(warm_start)
    if ws.ndim != 1 or not (ws.size == 0 or np.issubdtype(ws.dtype, np.integer)):
        raise GasbenchError(f"warm_start must be a list of candidate indices (whole numbers), got {warm_start!r}")
    bad = ws[(ws < 0) | (ws >= (n if n is not None else np.inf))]
    if bad.size:
        allowed = f"0..{n - 1}" if n is not None else ">= 0"
        raise GasbenchError(f"warm_start holds {int(bad[0])}, which is no candidate index ({allowed})")


def solve_exact(V: sp.spmatrix, cost: np.ndarray, time_limit: float = 300.0, mip_gap: float = 0.0,
                warm_start: np.ndarray | None = None, threads: int = 1) -> ExactResult:
    """Solve the cover ILP exactly (or to ``mip_gap``) within ``time_limit``.

    Args:
        V: ``(cells, candidates)`` visibility matrix (any sparse format, 0/1).
        cost: ``(candidates,)`` nonnegative costs t_c [e.g. s].
        time_limit: wall-clock budget for the whole call [s]; the best cover found and
            the proven bound are returned when it runs out.
        mip_gap: relative gap (objective − bound)/objective [-] at which to stop;
            0 proves optimality.
        warm_start: candidate indices of a cover (e.g. conv-SPP's ``selected``); it
            need not be valid, it is completed greedily.
        threads: HiGHS threads (1 keeps runs deterministic).

    Raises:
        InfeasibleError: a cell is seen by no candidate.
    """
    t0 = time.perf_counter()
    check_solver_options(time_limit, mip_gap, threads)
    deadline = t0 + float(time_limit)
    V = visibility_matrix(V)
    check_warm_start(warm_start, V.shape[1])
    cost = np.asarray(cost, dtype=float)
    if cost.shape != (V.shape[1],):
        raise ValueError(f"cost has shape {cost.shape}, expected ({V.shape[1]},)")
    info: dict[str, Any] = {"rows": V.shape[0], "cols": V.shape[1]}
    if V.shape[0] == 0:
        return ExactResult(np.zeros(0, np.int64), 0.0, 0.0, True, "empty", info)
    q = integer_scale(cost)
    integral = q is not None
    # Work in units of q, else of the dearest candidate: the tolerances below (and
    # HiGHS's) are absolute, so costs of order 1e-6 s would otherwise pass for ties.
    top = float(cost.max()) if cost.size else 0.0
    scale = q if q is not None else (top if top > 0 else 1.0)
    info["cost_unit"] = scale if integral else None
    c = cost / scale

    def lift(b: float) -> float:  # a bound in units of q, rounded up when integral
        return math.ceil(b - _TOL) if integral and np.isfinite(b) else b

    try:
        red = reduce_cover(V, c)
    except ValueError:
        bad = np.flatnonzero(np.diff(V.indptr) == 0)
        raise InfeasibleError(f"{bad.size} free cell(s) seen by no candidate (free-cell indices "
                              f"{bad[:5].tolist()}{' ...' if bad.size > 5 else ''})") from None
    t1 = time.perf_counter()
    info.update(t_reduce=t1 - t0, reduced_rows=red.A.shape[0], reduced_cols=red.A.shape[1],
                fixed_by_reduction=int(red.fixed.size))

    def result(x_red: np.ndarray, bound_red: float, status_hint: str) -> ExactResult:
        sel = red.expand(x_red)
        obj_u = float(c[sel].sum()) if sel.size else 0.0
        bound_u = min(lift(red.fixed_cost + bound_red), obj_u)
        optimal = bound_u >= obj_u - _TOL * max(1.0, obj_u)
        status = "optimal" if optimal else status_hint
        info["t_total"] = time.perf_counter() - t0
        return ExactResult(sel, obj_u * scale, bound_u * scale, optimal, status, info)

    if red.A.shape[0] == 0:
        return result(np.zeros(red.A.shape[1]), 0.0, "optimal")
    x = _start(red, warm_start)
    U = float(red.cost[x].sum())
    t2 = time.perf_counter()
    info.update(t_start=t2 - t1, start_objective=(U + red.fixed_cost) * scale)
    # The LP is solved again inside the MIP; cap this early look at a fifth of the budget.
    z_lp, dj, lp_status = _lp(red.A, red.cost, min(deadline - time.perf_counter(), 0.2 * float(time_limit)))
    t3 = time.perf_counter()
    info.update(t_lp=t3 - t2, lp_bound=(red.fixed_cost + z_lp) * scale, lp_status=lp_status)
    bound = max(z_lp, 0.0)  # costs are nonnegative
    if lift(z_lp) >= U - _TOL or time.perf_counter() >= deadline:
        return result(x, bound, "time_limit")
    # Reduced-cost fixing: with an integral objective, a better cover costs <= U - 1.
    A = red.A
    keep = np.ones(A.shape[1], dtype=bool)
    if integral and dj is not None:
        keep = ~(dj > (U - 1.0) - z_lp + 1e-7) | x
    info["fixed_by_reduced_cost"] = int((~keep).sum())
    cols = np.flatnonzero(keep)
    A_k = sp.csc_matrix(A[:, cols])
    if (np.diff(sp.csr_matrix(A_k).indptr) == 0).any():  # some cell only coverable by fixed columns
        return result(x, U, "optimal")
    abs_gap = 1.0 - 1e-6 if integral else 0.0
    xm, bd, hs, nodes = _mip(A_k, red.cost[cols], x[cols], deadline - time.perf_counter(), mip_gap, abs_gap,
                             threads)
    info.update(t_mip=time.perf_counter() - t3, highs_status=hs, nodes=nodes)
    if xm is not None:
        full = np.zeros(A.shape[1], dtype=bool)
        full[cols] = xm
        covered = np.asarray(sp.csr_matrix(A) @ full.astype(np.int64)).ravel() > 0
        if covered.all() and red.cost[full].sum() <= U + _TOL:
            x, U = full, float(red.cost[full].sum())
    # The MIP ran with columns fixed to 0 that cannot be in a cover cheaper than the
    # start; its bound is valid only below that start value.
    if np.isfinite(bd):
        bound = max(bound, bd if keep.all() else min(bd, float(red.cost[x].sum())))
    status = "gap" if hs == "Optimal" else "time_limit"
    return result(x, bound, status)
