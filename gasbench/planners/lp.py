"""LP and ILP back ends for the cover problem min t·x s.t. A x >= 1, 0 <= x <= 1.

Each LP class is built once for a problem and then solved repeatedly with new costs
(``solve(c) -> x``), which is what the re-weighting of conv-SPP needs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.sparse as sp

from gasbench.errors import GasbenchError
from gasbench.planners.greedy import greedy_core as _greedy_core

__all__ = [
    "ColumnGenerationLP",
    "CvxpyLP",
    "FullHighsLP",
    "RowColumnGenerationLP",
    "cover_mip",
    "highs",
    "pass_cover_model",
    "run_lp",
    "solve_ilp",
    "status_name",
]


# HiGHS's simplex_strategy values: dual simplex (its default) and primal simplex.
DUAL_SIMPLEX, PRIMAL_SIMPLEX = 1, 4


def highs(time_limit: float | None = None, threads: int = 1) -> Any:
    """A silent, seeded HiGHS instance (``highspy.Highs``; banner suppressed) [time limit in s]."""
    import highspy

    from gasbench.quiet import quiet_c_output

    with quiet_c_output():  # HiGHS prints its banner on stdout when constructed
        h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("threads", threads)
    h.setOptionValue("random_seed", 0)
    if time_limit is not None:
        h.setOptionValue("time_limit", float(time_limit))
    return h


def pass_cover_model(h: Any, A: sp.csc_matrix, cost: np.ndarray, integer: bool) -> None:
    """Load min cost·x s.t. A x >= 1, 0 <= x <= 1 (x integral if ``integer``) into HiGHS ``h``."""
    import highspy

    A = sp.csc_matrix(A)
    lp = highspy.HighsLp()
    n_rows, n_cols = A.shape
    lp.num_col_ = n_cols
    lp.num_row_ = n_rows
    lp.col_cost_ = np.asarray(cost, dtype=float)
    lp.col_lower_ = np.zeros(n_cols)
    lp.col_upper_ = np.ones(n_cols)
    lp.row_lower_ = np.ones(n_rows)
    lp.row_upper_ = np.full(n_rows, highspy.kHighsInf)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = A.indptr.astype(np.int32)
    lp.a_matrix_.index_ = A.indices.astype(np.int32)
    lp.a_matrix_.value_ = np.ones(A.nnz)
    if integer:
        lp.integrality_ = [highspy.HighsVarType.kInteger] * n_cols
    h.passModel(lp)


def status_name(h: Any) -> str:
    """HiGHS's model status of ``h`` as text (e.g. ``Optimal``)."""
    return h.modelStatusToString(h.getModelStatus())


def run_lp(h: Any) -> None:
    """Solve the LP held by ``h``; anything but an optimum is an error naming HiGHS's status."""
    h.run()
    status = status_name(h)
    if status != "Optimal":
        raise GasbenchError(f"conv-SPP LP did not solve (HiGHS: {status})")


def cover_mip(A: sp.csc_matrix, cost: np.ndarray, time_limit: float, mip_gap: float = 0.0,
              abs_gap: float = 0.0, start: np.ndarray | None = None, fixed_ones: np.ndarray | None = None,
              threads: int = 1, node_limit: int | None = None) -> tuple[np.ndarray | None, float, float, str, int]:
    """HiGHS on the cover ILP (A, cost) [time limit in s].

    ``node_limit`` caps the branch-and-bound nodes (HiGHS's ``mip_max_nodes``): unlike
    the time limit, where it stops does not depend on the machine's speed.  HiGHS
    reports a reached node limit as ``Solution limit reached``, even when the bound has
    met the objective by then: compare the two to know whether it is proven.

    Returns (x or None if no solution, objective, dual bound, HiGHS status, nodes).
    """
    import highspy

    h = highs(max(time_limit, 0.01), threads)
    h.setOptionValue("mip_rel_gap", float(mip_gap))
    h.setOptionValue("mip_abs_gap", float(abs_gap))
    if node_limit is not None and h.setOptionValue("mip_max_nodes", int(node_limit)) != highspy.HighsStatus.kOk:
        raise GasbenchError(f"HiGHS refused node limit {node_limit!r} (mip_max_nodes: an integer in [0, 2^31 - 1])")
    pass_cover_model(h, A, cost, integer=True)
    if fixed_ones is not None and fixed_ones.size:
        h.changeColsBounds(fixed_ones.size, fixed_ones.astype(np.int32), np.ones(fixed_ones.size),
                           np.ones(fixed_ones.size))
    if start is not None:
        sol = highspy.HighsSolution()
        sol.col_value = np.asarray(start, dtype=float)
        sol.value_valid = True
        h.setSolution(sol)
    h.run()
    status = status_name(h)
    info = h.getInfo()
    x = np.asarray(h.getSolution().col_value)
    nodes = int(info.mip_node_count)
    if x.size != A.shape[1] or not np.isfinite(info.objective_function_value):
        return None, math.inf, float(info.mip_dual_bound), status, nodes
    return x, float(info.objective_function_value), float(info.mip_dual_bound), status, nodes


def solve_ilp(A: sp.csc_matrix, cost: np.ndarray, time_limit: float, mip_gap: float = 0.0,
              start: np.ndarray | None = None, fixed_ones: np.ndarray | None = None,
              threads: int = 1) -> tuple[np.ndarray, float, float, str]:
    """Solve the cover ILP on (A, cost); returns (x, objective, bound, HiGHS status).

    Without a solution x is all zeros, the objective inf and the bound -inf.
    """
    x, obj, bound, status, _ = cover_mip(A, cost, time_limit, mip_gap, start=start, fixed_ones=fixed_ones,
                                         threads=threads)
    if x is None:
        return np.zeros(A.shape[1]), math.inf, -math.inf, status
    return x, obj, bound, status


class FullHighsLP:
    """The LP relaxation kept in one HiGHS model; only the costs change between solves."""

    def __init__(self, A: sp.csc_matrix, cost: np.ndarray):
        self.h = highs()
        pass_cover_model(self.h, A, cost, integer=False)
        self.n = A.shape[1]
        self.idx = np.arange(self.n, dtype=np.int32)
        self.first = True

    def solve(self, c: np.ndarray) -> np.ndarray:
        if not self.first:
            self.h.changeColsCost(self.n, self.idx, np.asarray(c, dtype=float))
            # After a cost change the old basis stays primal feasible: primal simplex.
            self.h.setOptionValue("simplex_strategy", PRIMAL_SIMPLEX)
        self.first = False
        run_lp(self.h)
        return np.asarray(self.h.getSolution().col_value)


class ColumnGenerationLP:
    """The LP relaxation by column generation on a kept HiGHS master (exact LP optimum).

    Only a few hundred of the tens of thousands of candidates are ever positive in the
    LP, so the master holds a working set of columns: it starts from a greedy cover
    (so it is feasible), and after each solve every candidate is priced with the row
    duals y (reduced cost t_c - Σ_{k seen by c} y_k, one sparse product); the most
    negative ones join the master, until none is negative.  The master is kept and
    warm-started across pricing rounds and across the re-weighting iterations.  It holds
    every row, so neither new columns nor new costs make its last basis primal
    infeasible: every solve after the first is by primal simplex from that basis
    (``primal_restart=False`` keeps HiGHS's default dual simplex, for comparisons).
    Measured in one run (``python experiments/lp_experiments.py cg-primal-ab indoor
    70_30_0 outdoor``): conv-SPP on this back end 27 s against 53 s on a 70 x 70 map and
    28 s against 40 s on outdoor, still slower than row and column generation.
    """

    def __init__(self, A: sp.csc_matrix, cost: np.ndarray, batch: int = 0, primal_restart: bool = True):
        self.A = sp.csc_matrix(A)
        self.AT = self.A.T.tocsr()
        self.n = self.A.shape[1]
        start = _greedy_core(self.AT, np.asarray(cost, float), np.zeros(self.A.shape[0], dtype=bool))
        self.in_master = np.zeros(self.n, dtype=bool)
        self.master = list(start.tolist())
        self.in_master[start] = True
        sub = self.A[:, start]
        self.h = highs()
        pass_cover_model(self.h, sub, np.asarray(cost, float)[start], integer=False)
        self.batch = batch or max(200, self.A.shape[0] // 4)
        self.primal_restart = primal_restart
        self.rounds = 0  # master solves so far

    def _add(self, cols: np.ndarray, c: np.ndarray) -> None:
        sub = self.A[:, cols]
        k = cols.size
        self.h.addCols(k, c[cols].astype(float), np.zeros(k), np.ones(k), sub.nnz,
                       sub.indptr[:-1].astype(np.int32), sub.indices.astype(np.int32), np.ones(sub.nnz))
        self.master.extend(cols.tolist())
        self.in_master[cols] = True

    def solve(self, c: np.ndarray) -> np.ndarray:
        c = np.asarray(c, dtype=float)
        m = np.asarray(self.master, dtype=np.int32)
        self.h.changeColsCost(m.size, np.arange(m.size, dtype=np.int32), c[m])
        while True:
            if self.rounds == 1 and self.primal_restart:  # from now on the basis stays primal feasible
                self.h.setOptionValue("simplex_strategy", PRIMAL_SIMPLEX)
            run_lp(self.h)
            self.rounds += 1
            sol = self.h.getSolution()
            y = np.asarray(sol.row_dual)
            reduced = c - self.AT @ y
            reduced[self.in_master] = 0.0
            neg = np.flatnonzero(reduced < -1e-9)
            if neg.size == 0:
                break
            if neg.size > self.batch:
                neg = neg[np.argpartition(reduced[neg], self.batch)[: self.batch]]
            self._add(np.sort(neg), c)
        x = np.zeros(self.n)
        x[np.asarray(self.master)] = np.asarray(sol.col_value)
        return x


class RowColumnGenerationLP:
    """The LP relaxation by row *and* column generation on a kept HiGHS master (exact).

    The cover LPs of large maps are dense (each candidate sees hundreds of cells) and
    very degenerate, so simplex iterations on the full model are expensive.  At the
    optimum only a small part of it matters: ~20 % of the rows are tight and ~5 % of
    the columns are positive.  The master therefore holds a working set of rows R and
    columns C:

    * C starts from a greedy cover, so the master is feasible for every row set;
    * R starts from up to ``first_rows`` mutually dissimilar rows, taken in order of
      increasing coverage count (hard-to-cover cells first);
    * after each master solve the columns are priced with the master row duals
      (reduced cost c - A_Rᵀ y_R) and the rows outside R are checked against the
      master solution (A x >= 1).  The most negative columns and the most violated,
      mutually dissimilar rows join the master (``col_batch`` / ``row_batch`` per
      round); "dissimilar" means a row is skipped when at least ``overlap`` of its
      candidates also see a row already picked in this round — one violated cell per
      neighbourhood is enough, its neighbours are usually fixed with it.

    When no column prices out and no row is violated, x is feasible for the full LP and
    optimal for a relaxation of it, hence optimal.  The master is warm-started across
    rounds and across re-weighting iterations.  Only costs change between iterations,
    which leaves the last basis primal feasible, so the first master solve after it is
    by primal simplex (the default dual simplex would start from a dual infeasible
    basis); the rounds that add rows and columns use the dual.  Measured in one run on
    outdoor and ten 70 x 70 maps (``python experiments/lp_experiments.py primal-ab
    outdoor 70_30_0 ...``): 12-21 % fewer simplex iterations per map, and 28 % less
    time in the re-weighted LPs over the ten maps.

    Args:
        A: ``(rows, cols)`` bool, every row covered by some column.
        cost: ``(cols,)`` positive costs of the first solve (for the greedy start).
        first_rows: size of the initial row set.
        row_batch: most rows added per round.
        col_batch: most columns added per round.
        overlap: row-similarity threshold of the row selection, in (0, 1].
        rows: initial row set instead of the ``first_rows`` dissimilar ones (a warm start
            from a predicted working set, e.g. a previous solve's tight rows).
        cols: columns to start with; a greedy cover joins them unless they cover every
            row already (the restricted LPs start from all their columns).
        primal_restart: re-solve new costs by primal simplex from the last basis;
            ``False`` keeps HiGHS's default dual simplex there too (for comparisons).
    """

    def __init__(self, A: sp.csc_matrix, cost: np.ndarray, first_rows: int = 200, row_batch: int = 200,
                 col_batch: int = 200, overlap: float = 0.3, rows: np.ndarray | None = None,
                 cols: np.ndarray | None = None, primal_restart: bool = True):
        import highspy

        self._inf = highspy.kHighsInf
        self.A = sp.csc_matrix(A, dtype=bool)
        self.R = self.A.tocsr()
        self.m, self.n = self.A.shape
        self.row_batch, self.col_batch, self.overlap = row_batch, col_batch, overlap
        self.primal_restart = primal_restart
        cost = np.asarray(cost, dtype=float)
        self.row_pos = np.full(self.m, -1, dtype=np.int64)   # master index of each row, -1 if out
        self.col_pos = np.full(self.n, -1, dtype=np.int64)
        self.rows: list[int] = []
        self.cols: list[int] = []
        self.h = highs()
        start = np.zeros(0, dtype=np.int64) if cols is None else np.unique(np.asarray(cols, dtype=np.int64))
        seen = np.zeros(self.m, dtype=bool)
        seen[self.A[:, start].indices] = True
        if not seen.all():  # a greedy cover keeps the master feasible for every row set
            start = np.union1d(start, _greedy_core(self.A.T.tocsr(), cost, np.zeros(self.m, dtype=bool)))
        self._add_cols(start, cost)
        if rows is None:
            counts = np.diff(self.R.indptr)
            rows = self._dissimilar(np.argsort(counts, kind="stable"), first_rows)
        self._add_rows(np.unique(np.asarray(rows, dtype=np.int64)))
        self.rounds = 0  # master solves so far

    def _dissimilar(self, candidates: np.ndarray, k: int) -> np.ndarray:
        """Up to k of ``candidates`` (in order), skipping rows similar to one already taken."""
        blocked = np.zeros(self.m, dtype=bool)
        out: list[int] = []
        ip, ind, cp, cind = self.R.indptr, self.R.indices, self.A.indptr, self.A.indices
        for i in candidates.tolist():
            if blocked[i]:
                continue
            out.append(i)
            if len(out) >= k:
                break
            cols = ind[ip[i]:ip[i + 1]]
            if cols.size == 0:
                continue
            seen = np.concatenate([cind[cp[j]:cp[j + 1]] for j in cols.tolist()])
            blocked |= np.bincount(seen, minlength=self.m) >= self.overlap * cols.size
        return np.asarray(out, dtype=np.int64)

    def _add_cols(self, cols: np.ndarray, c: np.ndarray) -> None:
        k = cols.size
        sub = self.A[:, cols]
        keep = self.row_pos[sub.indices] >= 0
        owner = np.repeat(np.arange(k), np.diff(sub.indptr))[keep]
        idx = self.row_pos[sub.indices[keep]].astype(np.int32)
        starts = np.searchsorted(owner, np.arange(k)).astype(np.int32)
        self.h.addCols(k, c[cols].astype(float), np.zeros(k), np.ones(k), idx.size, starts, idx, np.ones(idx.size))
        self.col_pos[cols] = np.arange(len(self.cols), len(self.cols) + k)
        self.cols.extend(cols.tolist())

    def _add_rows(self, rows: np.ndarray) -> None:
        k = rows.size
        sub = self.R[rows]
        keep = self.col_pos[sub.indices] >= 0
        owner = np.repeat(np.arange(k), np.diff(sub.indptr))[keep]
        idx = self.col_pos[sub.indices[keep]].astype(np.int32)
        starts = np.searchsorted(owner, np.arange(k)).astype(np.int32)
        self.h.addRows(k, np.ones(k), np.full(k, self._inf), idx.size, starts, idx, np.ones(idx.size))
        self.row_pos[rows] = np.arange(len(self.rows), len(self.rows) + k)
        self.rows.extend(rows.tolist())

    def solve(self, c: np.ndarray) -> np.ndarray:
        """The exact LP optimum x (all ``n`` columns) for costs ``c``."""
        c = np.asarray(c, dtype=float)
        cols = np.asarray(self.cols, dtype=np.int64)
        self.h.changeColsCost(cols.size, np.arange(cols.size, dtype=np.int32), c[cols])
        # New costs leave the last basis primal feasible: primal simplex from it, once.
        restart = self.rounds > 0 and self.primal_restart
        if restart:
            self.h.setOptionValue("simplex_strategy", PRIMAL_SIMPLEX)
        while True:
            try:
                run_lp(self.h)
            finally:
                if restart:  # the generation rounds: HiGHS's default dual simplex
                    self.h.setOptionValue("simplex_strategy", DUAL_SIMPLEX)
                    restart = False
            self.rounds += 1
            sol = self.h.getSolution()
            y = np.zeros(self.m)
            y[np.asarray(self.rows, dtype=np.int64)] = np.asarray(sol.row_dual)
            x = np.zeros(self.n)
            x[cols] = np.asarray(sol.col_value)
            reduced = c - self.R.T @ y
            reduced[cols] = 0.0
            neg = np.flatnonzero(reduced < -1e-9)
            cover = self.A @ x
            viol = np.flatnonzero((cover < 1.0 - 1e-7) & (self.row_pos < 0))
            if neg.size == 0 and viol.size == 0:
                return x
            if neg.size > self.col_batch:
                neg = neg[np.argsort(reduced[neg], kind="stable")[: self.col_batch]]
            if viol.size:
                viol = self._dissimilar(viol[np.argsort(cover[viol], kind="stable")], self.row_batch)
            if neg.size:
                self._add_cols(np.sort(neg), c)
            if viol.size:
                self._add_rows(np.sort(viol))
            cols = np.asarray(self.cols, dtype=np.int64)


class CvxpyLP:
    """The same LP through cvxpy; the weights are a Parameter so cvxpy can reuse work."""

    def __init__(self, A: sp.csc_matrix, cost: np.ndarray, solver: str):
        import cvxpy as cp

        self.cp = cp
        n = A.shape[1]
        self.x = cp.Variable(n)
        self.w = cp.Parameter(n, nonneg=True)
        objective = cp.Minimize(cp.multiply(self.w, np.asarray(cost, float)) @ self.x)
        self.A = A.astype(float)
        self.cover = self.A @ self.x >= 1
        self.problem = cp.Problem(objective, [self.cover, self.x >= 0, self.x <= 1])
        self.cost = np.asarray(cost, float)
        self.solver = solver
        #: A lower bound on the last LP's optimum, certified by its duals (see :meth:`solve`).
        self.dual_bound = -np.inf

    def solve(self, c: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.where(self.cost > 0, c / self.cost, 1.0)
        self.w.value = np.maximum(w, 0.0)
        # HiGHS keeps one thread scheduler per process, sized by its first run; a run that
        # asks for another thread count then does nothing (status "Not Set").  cvxpy's
        # HiGHS would ask for its default, breaking gasbench's own one-thread HiGHS runs.
        options = {"threads": 1} if str(self.solver).upper() == "HIGHS" else {}
        try:
            self.problem.solve(solver=self.solver, **options)
        except self.cp.error.SolverError as exc:
            raise GasbenchError(f"cvxpy solver {self.solver!r} failed: {exc}") from None
        if self.problem.status not in ("optimal", "optimal_inaccurate"):
            raise GasbenchError(f"conv-SPP LP did not solve (cvxpy/{self.solver}: {self.problem.status})")
        # An interior-point primal lies above the LP optimum by its tolerance, so its value
        # is no bound.  Any y >= 0 is: the dual of min cx, Ax >= 1, 0 <= x <= 1 is
        # max 1y - 1z, A'y - z <= c, y, z >= 0, and z = max(0, A'y - c) makes y feasible.
        y = np.maximum(np.asarray(self.cover.dual_value, dtype=float).ravel(), 0.0)
        self.dual_bound = float(y.sum() - np.maximum(self.A.T @ y - c, 0.0).sum())
        return np.clip(np.asarray(self.x.value, dtype=float), 0.0, 1.0)


