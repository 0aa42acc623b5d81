"""Cover planners: the fewest/cheapest sensing configurations that see every free cell.

The problem (paper Eq. 1) is the set-cover ILP

    min  Σ_c t_s(c) x_c   s.t.  V x >= 1,  x in {0, 1}^n

with V the visibility matrix (cells x candidates) and t_s the sensing time [s].
Three planners share one interface, :func:`plan_cover`, and return a :class:`Cover`:

* ``conv-spp`` — the paper's Algorithm 1: re-weighted ℓ1 LP relaxations (Eqs. 2-4)
  shrink the support, then the ILP is solved on the support only;
* ``exact`` — the full ILP with HiGHS, warm-started, with a time limit and gap;
* ``greedy`` — the classic greedy set cover (most newly seen cells per second).

The exact reductions of :mod:`gasbench.planners.reduce` shrink the exact ILP and
conv-SPP's final ILP on the support; conv-SPP's LPs run on the full problem (their
column generation never looks at the columns the reductions would drop).
"""

from __future__ import annotations

import dataclasses
import enum
import inspect
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp

from gasbench.errors import GasbenchError, InfeasibleError
from gasbench.planners.greedy import greedy_core as _greedy_core
from gasbench.planners.lp import ColumnGenerationLP, CvxpyLP, FullHighsLP, RowColumnGenerationLP, cover_mip
from gasbench.planners.reduce import Reduced, reduce_cover, visibility_matrix

__all__ = [
    "COVER_PLANNERS",
    "ConvSPPOptions",
    "Cover",
    "CoverPlanner",
    "CoverStatus",
    "LPBackend",
    "check_options",
    "conv_spp",
    "conv_spp_options",
    "exact_cover",
    "greedy_cover",
    "plan_cover",
]


class CoverPlanner(enum.StrEnum):
    CONV_SPP = "conv-spp"
    EXACT = "exact"
    GREEDY = "greedy"


class CoverStatus(enum.StrEnum):
    OPTIMAL = "optimal"              # proven optimal (exact)
    FEASIBLE = "feasible"            # a valid cover, optimality not claimed
    TIME_LIMIT = "time_limit"        # valid incumbent, the solver stopped at its limit
    REPAIRED = "repaired"            # the support ILP missed cells; completed greedily
    INFEASIBLE = "infeasible"


class LPBackend(enum.StrEnum):
    HIGHS = "highs"                  # highspy, row + column generation on a kept, warm-started model
    HIGHS_CG = "highs-cg"            # highspy, column generation only
    HIGHS_FULL = "highs-full"        # highspy, the whole LP kept and warm-started
    CVXPY = "cvxpy"                  # reference path, as the paper's CVX


@dataclasses.dataclass(frozen=True)
class Cover:
    """A set of configurations covering every free cell.

    Attributes:
        selected: sorted candidate indices.
        objective: Σ t_s of the selection [s].
        lower_bound: a proven lower bound on the optimum [s] (LP relaxation or MIP bound).
        status: see :class:`CoverStatus`.
        planner: which planner produced it.
        trace: per-iteration records (conv-SPP: k, eps, lp objective, support size, s).
        timings: seconds per stage.
        info: planner-specific figures (reduced sizes, gap, ...).
    """

    selected: np.ndarray
    objective: float
    lower_bound: float
    status: CoverStatus
    planner: str
    trace: tuple[dict[str, Any], ...] = ()
    timings: dict[str, float] = dataclasses.field(default_factory=dict)
    info: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def n_selected(self) -> int:
        return int(self.selected.size)

    @property
    def gap(self) -> float:
        """Relative gap (objective − bound) / objective."""
        return 0.0 if self.objective <= 0 else (self.objective - self.lower_bound) / self.objective


@dataclasses.dataclass(frozen=True)
class ConvSPPOptions:
    """Algorithm 1 settings; defaults follow the authors' code.

    Attributes:
        max_iterations: iteration cap (150).
        patience: stop when the support has not shrunk for this many iterations (5).
        tau: ℓ0_τ support threshold (1e-2).
        fix_threshold: columns with x >= this in the last LP are fixed to 1 in the final
            ILP (0.99); ``None`` fixes nothing.
        support_target: stop early once the support is at most this many columns.
        backend: LP back end (``highs`` or ``cvxpy``).
        cvxpy_solver: solver name for the cvxpy back end (e.g. ``HIGHS``, ``CLARABEL``).
        ilp_time_limit: time limit of the final ILP on the support [s] (``inf``: none), a
            safety net behind the node limit.
        ilp_node_limit: branch-and-bound nodes of the final ILP (1000); ``None`` proves
            the support optimum, as the paper does, up to ``ilp_time_limit``.  The node
            limit keeps conv-SPP deterministic where a time limit would not be (the
            result would depend on the machine's speed) unless the time limit comes
            first, and it ends the long proofs:
            HiGHS mostly finds the support optimum early and then spends the rest
            proving it, up to 6114 nodes on one 70 x 70 map.  Measured on the 480
            maps of ``experiments/fig7.yaml`` (``python experiments/lp_experiments.py
            node-limits 3 5 ... 70``): 8 need more than 1000 nodes to prove the support
            optimum; on 2 of them (70 x 70, φ = 90°) 1000 nodes end one configuration
            above it, and 1, 10 or 100 nodes also on two 50 x 50 maps.
        restrict_support: solve the re-weighted LPs (k >= 2) over the columns positive in
            the first LP only (exact first LP, so the lower bound is unchanged).  A
            documented departure from Algorithm 1 for speed: zero columns carry the
            largest weight and practically never return.  ``False`` is the paper's.
        reduce_rounds: rounds of the exact reductions before the LPs.  0 (the default)
            only checks that every cell is seen: on the big maps a round costs 2-3 s and
            drops 0 rows and 10-20 % of the columns, which the column-generation LP
            never looks at anyway (measured: first LP 6.8 s reduced, 7.0 s not).  The
            support ILP is always reduced (see ``_support_ilp``).
    """

    max_iterations: int = 150
    patience: int = 5
    tau: float = 1e-2
    fix_threshold: float | None = 0.99
    support_target: int = 0
    backend: LPBackend = LPBackend.HIGHS
    cvxpy_solver: str = "HIGHS"
    ilp_time_limit: float = 20.0
    ilp_node_limit: int | None = 1000
    reduce_rounds: int = 0
    restrict_support: bool = True

    def __post_init__(self) -> None:
        def need(ok: bool, name: str, allowed: str) -> None:
            if not ok:
                raise GasbenchError(f"conv-spp option {name}={getattr(self, name)!r}; allowed: {allowed}")

        def whole(v: object) -> bool:
            return isinstance(v, int | np.integer) and not isinstance(v, bool)

        def real(v: object) -> bool:
            return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool) and v == v

        need(whole(self.max_iterations) and self.max_iterations >= 1, "max_iterations", "an integer >= 1")
        need(whole(self.patience) and self.patience >= 1, "patience", "an integer >= 1")
        need(whole(self.reduce_rounds) and self.reduce_rounds >= 0, "reduce_rounds", "an integer >= 0")
        need(whole(self.support_target) and self.support_target >= 0, "support_target", "an integer >= 0")
        need(real(self.tau) and 0 < self.tau < 1, "tau", "a number in (0, 1)")
        need(self.fix_threshold is None or (real(self.fix_threshold) and 0 < self.fix_threshold <= 1),
             "fix_threshold", "None or a number in (0, 1]")
        need(self.ilp_node_limit is None or (whole(self.ilp_node_limit) and 0 <= self.ilp_node_limit < 2**31),
             "ilp_node_limit", f"None or an integer in [0, {2**31 - 1}] (HiGHS's mip_max_nodes)")
        need(real(self.ilp_time_limit) and self.ilp_time_limit > 0, "ilp_time_limit",
             "a number of seconds > 0 (inf for none), written .inf in YAML")
        need(isinstance(self.cvxpy_solver, str) and bool(self.cvxpy_solver), "cvxpy_solver",
             "a cvxpy solver name, e.g. 'HIGHS' or 'CLARABEL'")


def epsilon(k: int) -> float:
    """ε_k = (1/(e−1))^(1+(k−1)·0.1), paper Eq. 4 (k = 1, 2, ...)."""
    return (1.0 / (math.e - 1.0)) ** (1.0 + (k - 1) * 0.1)


# -- planners -------------------------------------------------------------------------

def _reduce(V: sp.spmatrix, cost: np.ndarray, rounds: int = 3) -> Reduced:
    try:
        return reduce_cover(V, cost, max_rounds=rounds)
    except ValueError:
        counts = np.diff(sp.csr_matrix(V).indptr)
        bad = np.flatnonzero(counts == 0)
        raise InfeasibleError(
            f"{bad.size} free cell(s) seen by no candidate (free-cell indices {bad[:5].tolist()}"
            f"{' ...' if bad.size > 5 else ''})"
        ) from None


def _repair(V: sp.csr_matrix, cost: np.ndarray, selected: np.ndarray) -> tuple[np.ndarray, bool]:
    """Add greedy picks until every cell is covered; returns (selection, repaired?)."""
    VT = V.T.tocsr()
    covered = np.zeros(V.shape[0], dtype=bool)
    if selected.size:
        covered[VT[selected].indices] = True
    if covered.all():
        return selected, False
    extra = _greedy_core(VT, cost, covered.copy())
    return np.union1d(selected, extra).astype(np.int64), True


def _costs(V: sp.spmatrix, cost: np.ndarray) -> np.ndarray:
    """``cost`` as floats, checked: one finite, nonnegative sensing time [s] per candidate."""
    c = np.asarray(cost, dtype=float)
    if c.shape != (V.shape[1],):
        raise GasbenchError(f"cost has shape {c.shape}; expected ({V.shape[1]},), one per candidate")
    bad = np.flatnonzero(~np.isfinite(c) | (c < 0))
    if bad.size:
        raise GasbenchError(f"cost of candidate {int(bad[0])} is {float(c[bad[0]])!r}; costs must be finite and >= 0 s")
    return c


def _objective(cost: np.ndarray, selected: np.ndarray) -> float:
    return float(cost[selected].sum()) if selected.size else 0.0


def _make_lp(A: sp.csc_matrix, cost: np.ndarray, options: ConvSPPOptions, rows: np.ndarray | None = None):
    """The LP back end; ``rows`` seeds the row/column-generation master with those rows
    and every column (the restricted LPs, whose columns are few)."""
    if options.backend == LPBackend.HIGHS:
        if rows is not None:
            return RowColumnGenerationLP(A, cost, rows=rows, cols=np.arange(A.shape[1]))
        return RowColumnGenerationLP(A, cost)
    if options.backend == LPBackend.HIGHS_CG:
        return ColumnGenerationLP(A, cost)
    if options.backend == LPBackend.HIGHS_FULL:
        return FullHighsLP(A, cost)
    if options.backend == LPBackend.CVXPY:
        return CvxpyLP(A, cost, options.cvxpy_solver)
    raise GasbenchError(f"unknown LP backend {options.backend!r}; allowed: {', '.join(LPBackend)}")


def _support_ilp(A: sp.csc_matrix, cost: np.ndarray, fix: np.ndarray, time_limit: float,
                 node_limit: int | None = None) -> tuple[np.ndarray, str, dict[str, Any]]:
    """Eq. 1 on the support: columns ``fix`` forced in, the rest reduced exactly, then HiGHS.

    With a hundred columns left most of the thousands of rows are implied by others, so
    the exact reductions shrink the ILP several-fold before branch and bound.  Measured
    on a 70 x 70 map (r = 30): 4410 rows and a 100-column support with 29 fixed leave
    308 x 71, proven optimal in 0.6 s; before this step the support ILP of that map ran
    into its 20 s limit.  Returns (chosen column indices of A, HiGHS status, details:
    reduced rows and cols, nodes, and the support ILP's bound and objective in ``cost``'s
    units); no columns when the support misses a cell or HiGHS found no solution.  At
    the time or node limit the incumbent is returned (status ``Time limit reached`` or
    ``Solution limit reached``); it starts from greedy, so it is a cover of the support.
    """
    A = sp.csc_matrix(A)
    none = {"rows": 0, "cols": 0, "nodes": 0, "bound": math.nan, "objective": math.nan}
    if A.shape[1] == 0 or (np.diff(A.tocsr().indptr) == 0).any():
        return np.zeros(0, dtype=np.int64), "support misses cells", none
    covered = (np.asarray(A[:, fix].sum(axis=1)).ravel() > 0) if fix.size else np.zeros(A.shape[0], bool)
    rest = np.setdiff1d(np.arange(A.shape[1]), fix)
    if covered.all():
        obj = _objective(cost, fix)
        return np.sort(fix).astype(np.int64), "Optimal", {"rows": 0, "cols": 0, "nodes": 0, "bound": obj,
                                                          "objective": obj}
    red = reduce_cover(A[~covered][:, rest], cost[rest], max_rounds=10)
    details: dict[str, Any] = {"rows": int(red.A.shape[0]), "cols": int(red.A.shape[1]), "nodes": 0}
    chosen = [fix, rest[red.fixed]]
    status = "Optimal"
    base = _objective(cost, fix) + red.fixed_cost
    bound = objective = base
    if red.A.shape[0]:
        start = np.zeros(red.A.shape[1])
        start[_greedy_core(red.A.T.tocsr(), red.cost, np.zeros(red.A.shape[0], dtype=bool))] = 1.0
        xs, obj, bd, status, nodes = cover_mip(red.A, red.cost, time_limit, start=start, node_limit=node_limit)
        details["nodes"] = nodes
        if xs is None or status not in ("Optimal", "Time limit reached", "Solution limit reached"):
            return np.zeros(0, dtype=np.int64), status, {**none, **details}
        chosen.append(rest[red.cols[xs > 0.5]])
        bound, objective = base + max(bd, 0.0), base + obj
    details.update(bound=bound, objective=objective)
    return np.unique(np.concatenate(chosen)).astype(np.int64), status, details


def conv_spp(V: sp.spmatrix, cost: np.ndarray, options: ConvSPPOptions = ConvSPPOptions()) -> Cover:
    """Algorithm 1 (paper §IV): convex relaxation with re-weighting, then the ILP on the support.

    1. W = 1; solve min (W∘t)ᵀx s.t. Vx >= 1, 0 <= x <= 1 (Eq. 2);
    2. W_i = ε_k / (x_i + ε_k) (Eq. 3) with ε_k from Eq. 4; repeat while the ℓ0_τ support
       {i : x_i > τ} keeps shrinking (patience), up to the iteration cap;
    3. solve Eq. 1 on the support, with columns at x >= fix_threshold fixed to 1.

    The first LP's objective is a lower bound on the optimum.  The LPs and the ILP see
    the costs divided by the dearest one, so the result does not depend on the unit of
    time.  The LPs are degenerate, and which of their optima a solve ends at, hence the
    cover, used to change with the costs' scale: on one 20 x 20 map conv-SPP picked 8
    configurations at 1e-3, 9, 18 or 1e4 s each and 9 at 1 s; on indoor six scales gave
    six different covers of 31 or 32.  Fixing the scale makes the plan reproducible in
    any unit; it is not a better tie-break.
    """
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    V = visibility_matrix(V)
    cost = _costs(V, cost)
    top = float(cost.max()) if cost.size else 0.0
    scale = top if top > 0 else 1.0  # [s] per unit of the costs the solvers see
    c = cost / scale  # the costs in those units
    red = _reduce(V, c, options.reduce_rounds)
    timings["reduce"] = time.perf_counter() - t0
    info: dict[str, Any] = {"reduced_rows": red.A.shape[0], "reduced_cols": red.A.shape[1],
                            "fixed_by_reduction": int(red.fixed.size), "backend": str(options.backend)}
    if red.A.shape[0] == 0:  # the reductions solved it
        sel = red.fixed
        obj = _objective(cost, sel)
        timings["total"] = time.perf_counter() - t0
        return Cover(sel, obj, obj, CoverStatus.OPTIMAL, CoverPlanner.CONV_SPP, (), timings, info)
    t1 = time.perf_counter()
    lp = _make_lp(red.A, red.cost, options)
    W = np.ones(red.A.shape[1])
    trace = []
    best_support = math.inf
    stale = 0
    lower_bound = bound = -math.inf  # [s], and in the solvers' units
    x = np.zeros(red.A.shape[1])
    active: np.ndarray | None = None  # columns of the restricted LP (restrict_support)
    for k in range(1, options.max_iterations + 1):
        ts = time.perf_counter()
        if active is None:
            x = lp.solve(W * red.cost)
        else:
            x = np.zeros(red.A.shape[1])
            x[active] = lp.solve((W * red.cost)[active])
        support = int((x > options.tau).sum())
        lp_obj = float(red.cost @ x)
        if k == 1:  # in the solvers' units; an interior-point back end certifies its bound by duals
            bound = red.fixed_cost + min(lp_obj, getattr(lp, "dual_bound", math.inf))
            lower_bound = scale * bound
        eps = epsilon(k)
        trace.append({"k": k, "eps": eps, "lp_objective": scale * (red.fixed_cost + lp_obj),
                      "weighted_objective": scale * float((W * red.cost) @ x), "support": support,
                      "seconds": time.perf_counter() - ts})
        W = eps / (x + eps)
        if options.restrict_support and k == 1:
            # Later LPs only over the first LP's support: a column at 0 has the largest
            # weight (W = 1), so the weighted LPs have no reason to bring it back.  Their
            # master starts from the first LP's tight rows, which is where the weighted
            # optima bind too (`lp_experiments.py phases`: the second LP 1.22 -> 0.49 s
            # on outdoor and 1.47 -> 0.69 s on a 70 x 70 map, same iteration count; the
            # LPs are exact either way, but ties between optima may resolve otherwise).
            active = np.flatnonzero(x > 1e-9)
            tight = np.flatnonzero(red.A @ x <= 1.0 + 1e-9)
            lp = _make_lp(red.A[:, active], red.cost[active], options, rows=tight)
        if support < best_support:
            best_support, stale = support, 0
        else:
            stale += 1
        if stale >= options.patience or support <= options.support_target:
            break
    timings["lps"] = time.perf_counter() - t1
    info["iterations"] = len(trace)
    # Final ILP on the support.
    t2 = time.perf_counter()
    support_idx = np.flatnonzero(x > options.tau)
    fix = (np.flatnonzero(x[support_idx] >= options.fix_threshold)
           if options.fix_threshold is not None else np.zeros(0, dtype=int))
    info["support"] = int(support_idx.size)
    info["fixed_by_lp"] = int(fix.size)
    status = CoverStatus.FEASIBLE
    chosen, info["support_ilp_status"], info["support_ilp"] = _support_ilp(
        red.A[:, support_idx], red.cost[support_idx], fix, options.ilp_time_limit, options.ilp_node_limit)
    for key in ("bound", "objective"):  # in the solvers' units: back to seconds
        info["support_ilp"][key] *= scale
    chosen = red.cols[support_idx[chosen]]
    selected = np.union1d(red.fixed, chosen).astype(np.int64)
    selected, repaired = _repair(V, cost, selected)
    if repaired:
        status = CoverStatus.REPAIRED
    timings["ilp"] = time.perf_counter() - t2
    timings["total"] = time.perf_counter() - t0
    obj = _objective(cost, selected)
    # Optimality in the solvers' units, so that it does not depend on the unit either.
    o = _objective(c, selected)
    unit = float(c[0]) if c.size else 1.0
    if not repaired and o <= bound + 1e-9 * max(1.0, abs(o)):
        status = CoverStatus.OPTIMAL  # the bound is attained (e.g. every cost is 0)
    elif (not repaired and unit > 0 and np.allclose(c, unit, rtol=1e-9, atol=0.0)
          and o <= unit * math.ceil(bound / unit - 1e-6)):
        status = CoverStatus.OPTIMAL  # equal costs: the bound rounds up to whole configurations
    return Cover(selected, obj, lower_bound, status, CoverPlanner.CONV_SPP, tuple(trace), timings, info)


def exact_cover(V: sp.spmatrix, cost: np.ndarray, time_limit: float = 300.0, mip_gap: float = 0.0,
                warm_start: np.ndarray | None = None, threads: int = 1) -> Cover:
    """The full ILP (Eq. 1), solved by :func:`gasbench.planners.exact.solve_exact`.

    Reductions, an irredundant warm start (``warm_start``, else greedy), the LP bound
    with objective integrality and reduced-cost fixing, then HiGHS branch and bound.

    Args:
        time_limit: solver time limit [s]; the incumbent and the proven bound are reported.
        mip_gap: relative MIP gap at which to stop (0 proves optimality).
        warm_start: a selection (candidate indices) to start from, e.g. conv-SPP's.
        threads: HiGHS threads (1 keeps runs deterministic).
    """
    from gasbench.planners.exact import solve_exact

    t0 = time.perf_counter()
    V = visibility_matrix(V)
    cost = _costs(V, cost)
    if (np.diff(V.indptr) == 0).any():
        _reduce(V, cost)  # raises, naming the cells
    res = solve_exact(V, cost, time_limit=time_limit, mip_gap=mip_gap, warm_start=warm_start, threads=threads)
    if res.optimal:
        status = CoverStatus.OPTIMAL
    elif res.status == "time_limit":
        status = CoverStatus.TIME_LIMIT
    else:
        status = CoverStatus.FEASIBLE
    timings = {k[2:]: float(v) for k, v in res.info.items() if k.startswith("t_")}
    timings["total"] = time.perf_counter() - t0
    return Cover(res.selected, float(res.objective), float(min(res.bound, res.objective)), status,
                 CoverPlanner.EXACT, (), timings, dict(res.info))


def greedy_cover(V: sp.spmatrix, cost: np.ndarray) -> Cover:
    """Classic greedy set cover: repeatedly take the candidate with the most newly seen
    cells per second of sensing (lazy gains: ties go to the candidate re-evaluated
    first, else to the lowest index).  Its lower bound is the LP-free
    bound ``objective / H(max |T_c|)`` (the greedy approximation guarantee)."""
    t0 = time.perf_counter()
    V = visibility_matrix(V)
    cost = _costs(V, cost)
    if (np.diff(V.indptr) == 0).any():
        _reduce(V, cost)  # raises with the cells named
    sel = _greedy_core(V.T.tocsr(), cost, np.zeros(V.shape[0], dtype=bool))
    obj = _objective(cost, sel)
    max_set = int(np.diff(V.tocsc().indptr).max()) if V.nnz else 1
    harmonic = float(np.sum(1.0 / np.arange(1, max_set + 1)))
    timings = {"total": time.perf_counter() - t0}
    return Cover(sel, obj, obj / harmonic, CoverStatus.FEASIBLE, CoverPlanner.GREEDY, (), timings, {})


def plan_cover(V: sp.spmatrix, cost: np.ndarray, planner: str | CoverPlanner = CoverPlanner.CONV_SPP,
               **options: Any) -> Cover:
    """Run a cover planner by name (see :data:`COVER_PLANNERS`)."""
    try:
        key = CoverPlanner(planner)
    except ValueError:
        from gasbench.errors import did_you_mean

        names = [p.value for p in CoverPlanner]
        raise GasbenchError(
            f"unknown cover planner '{planner}'{did_you_mean(str(planner), names)}; allowed: {', '.join(names)}"
        ) from None
    fn = COVER_PLANNERS[key]
    if key != CoverPlanner.CONV_SPP:  # conv-SPP checks its options itself
        allowed = [n for n in inspect.signature(fn).parameters if n not in ("V", "cost")]
        bad = sorted(set(options) - set(allowed))
        if bad:
            raise GasbenchError(f"{key.value}: unknown option(s) {bad}; allowed: {allowed}")
    return fn(V, cost, **options)


def conv_spp_options(**kw: Any) -> ConvSPPOptions:
    """The :class:`ConvSPPOptions` of keyword options (``backend`` may be its name), checked:
    a :class:`GasbenchError` names an unknown option or a bad value and what is allowed."""
    fields = {f.name for f in dataclasses.fields(ConvSPPOptions)}
    bad = set(kw) - fields
    if bad:
        raise GasbenchError(f"conv-spp: unknown option(s) {sorted(bad)}; allowed: {sorted(fields)}")
    if "backend" in kw:
        try:
            kw["backend"] = LPBackend(kw["backend"])
        except ValueError:
            raise GasbenchError(f"conv-spp: unknown LP backend {kw['backend']!r}; allowed: "
                                f"{', '.join(LPBackend)}") from None
    return ConvSPPOptions(**kw)


def check_options(planner: str | CoverPlanner, options: dict[str, Any]) -> None:
    """Check a cover planner's options before it runs (names and values), with the errors
    :func:`plan_cover` would raise; the exact planner's ``warm_start`` indices are checked
    against the candidates when it runs."""
    from gasbench.planners.exact import check_solver_options, check_warm_start

    key = CoverPlanner(planner)
    if key == CoverPlanner.CONV_SPP:
        conv_spp_options(**options)
        return
    allowed = [n for n in inspect.signature(COVER_PLANNERS[key]).parameters if n not in ("V", "cost")]
    bad = sorted(set(options) - set(allowed))
    if bad:
        raise GasbenchError(f"{key.value}: unknown option(s) {bad}; allowed: {allowed}")
    if key == CoverPlanner.EXACT:
        try:  # the solver's own errors, which do not say which planner they are of
            check_solver_options(**{k: v for k, v in options.items() if k != "warm_start"})
            check_warm_start(options.get("warm_start"))
        except GasbenchError as exc:
            raise GasbenchError(f"{key.value}: {exc}") from None


def _conv_spp_entry(V: sp.spmatrix, cost: np.ndarray, **kw: Any) -> Cover:
    return conv_spp(V, cost, conv_spp_options(**kw))


COVER_PLANNERS: dict[CoverPlanner, Callable[..., Cover]] = {
    CoverPlanner.CONV_SPP: _conv_spp_entry,
    CoverPlanner.EXACT: exact_cover,
    CoverPlanner.GREEDY: greedy_cover,
}
