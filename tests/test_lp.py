"""The LP back ends of conv-SPP return the same LP optimum as the full HiGHS model."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

from gasbench.candidates import SensorGeometry, build_candidates
from gasbench.planners.lp import ColumnGenerationLP, CvxpyLP, FullHighsLP, RowColumnGenerationLP


def _instance(size: int, radius: float, fov_deg: float, seed: int) -> tuple[sp.csc_matrix, np.ndarray]:
    from gasbench.grid import random_map

    g = random_map(size, 0.1, seed=seed)
    c = build_candidates(g, SensorGeometry(4, radius, math.radians(fov_deg)))
    A = sp.csc_matrix(c.V)
    rng = np.random.default_rng(seed)
    cost = rng.uniform(1.0, 3.0, A.shape[1])  # sensing times [s]
    return A, cost


CASES = [(14, 6, 180, 1), (16, 8, 90, 2), (18, 5, 360, 3)]


def _cost_vectors(cost: np.ndarray, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(100 + seed)
    eps = 0.3
    x_fake = rng.uniform(0.0, 1.0, cost.size) * (rng.uniform(size=cost.size) < 0.1)
    return [cost, np.ones_like(cost), eps / (x_fake + eps) * cost, rng.uniform(0.01, 1.0, cost.size) * cost]


@pytest.fixture(scope="module", params=CASES, ids=lambda p: f"{p[0]}x{p[0]}-r{p[1]}-fov{p[2]}")
def case(request: pytest.FixtureRequest) -> tuple[sp.csc_matrix, np.ndarray, list[np.ndarray], list[float]]:
    size, radius, fov, seed = request.param
    A, cost = _instance(size, radius, fov, seed)
    costs = _cost_vectors(cost, seed)
    ref = FullHighsLP(A, cost)
    objs = [float(c @ ref.solve(c)) for c in costs]
    return A, cost, costs, objs


def _check(x: np.ndarray, A: sp.csc_matrix, c: np.ndarray, obj: float, tol: float) -> None:
    assert x.shape == (A.shape[1],)
    assert x.min() >= -tol and x.max() <= 1 + tol
    assert (A @ x).min() >= 1 - tol
    assert float(c @ x) == pytest.approx(obj, rel=tol, abs=tol)


@pytest.mark.parametrize("cls", [ColumnGenerationLP, RowColumnGenerationLP])
def test_generation_lps_match_full(case, cls) -> None:
    A, cost, costs, objs = case
    lp = cls(A, cost)
    for c, obj in zip(costs, objs, strict=True):  # re-solved with new costs, as conv-SPP does
        _check(lp.solve(c), A, c, obj, 1e-7)


def test_row_column_generation_small_batches(case) -> None:
    """Tiny batches force many generation rounds; the optimum must not change."""
    A, cost, costs, objs = case
    lp = RowColumnGenerationLP(A, cost, first_rows=3, row_batch=5, col_batch=5)
    for c, obj in zip(costs, objs, strict=True):
        _check(lp.solve(c), A, c, obj, 1e-7)
    assert lp.rounds > len(costs)


def test_row_column_generation_from_a_working_set(case) -> None:
    """A master seeded with a previous optimum's tight rows and positive columns is the
    same LP: it needs fewer rounds and finds the same optimum; a poor seed (one row, no
    extra columns) still ends at the optimum."""
    A, cost, costs, objs = case
    cold = RowColumnGenerationLP(A, cost, first_rows=3, row_batch=5, col_batch=5)
    x = cold.solve(costs[0])
    tight = np.flatnonzero(np.abs(A @ x - 1.0) < 1e-9)
    positive = np.flatnonzero(x > 1e-9)
    warm = RowColumnGenerationLP(A, cost, first_rows=3, row_batch=5, col_batch=5, rows=tight, cols=positive)
    _check(warm.solve(costs[0]), A, costs[0], objs[0], 1e-7)
    assert warm.rounds < cold.rounds
    poor = RowColumnGenerationLP(A, cost, row_batch=5, col_batch=5, rows=np.array([0]))
    for c, obj in zip(costs, objs, strict=True):
        _check(poor.solve(c), A, c, obj, 1e-7)


@pytest.mark.parametrize("primal_restart", [True, False])
def test_row_column_generation_from_all_columns(case, primal_restart) -> None:
    """conv-SPP's restricted LPs: a master holding every column from the start and a few
    rows, re-solved with new costs after each solve (by primal simplex from the last
    basis, or HiGHS's dual), ends at the optimum every time."""
    A, cost, costs, objs = case
    lp = RowColumnGenerationLP(A, cost, rows=np.array([0, A.shape[0] - 1]), cols=np.arange(A.shape[1]),
                               primal_restart=primal_restart)
    for c, obj in zip(costs + costs[::-1], objs + objs[::-1], strict=True):
        _check(lp.solve(c), A, c, obj, 1e-7)


def _strategies_used(monkeypatch) -> list[int]:
    """HiGHS's ``simplex_strategy`` at each LP solve from now on (1 dual, 4 primal)."""
    import gasbench.planners.lp as lpmod

    used: list[int] = []
    real = lpmod.run_lp

    def spy(h) -> None:
        used.append(int(h.getOptionValue("simplex_strategy")[1]))
        real(h)

    monkeypatch.setattr(lpmod, "run_lp", spy)
    return used


@pytest.mark.parametrize("primal_restart", [True, False])
def test_row_column_generation_restarts_new_costs_by_primal_simplex(case, monkeypatch, primal_restart) -> None:
    """The first master solve after a cost change runs primal simplex from the last basis
    (still primal feasible), every other solve HiGHS's dual simplex, also when a solve
    fails; ``primal_restart=False`` keeps the dual throughout."""
    import gasbench.planners.lp as lpmod

    A, cost, costs, _ = case
    lp = RowColumnGenerationLP(A, cost, first_rows=3, row_batch=5, col_batch=5, primal_restart=primal_restart)
    used = _strategies_used(monkeypatch)
    starts = []
    for c in costs:
        starts.append(len(used))
        lp.solve(c)
    first = [used[i] for i in starts]
    rest = [u for i, u in enumerate(used) if i not in starts]
    assert first == [1] + [4 if primal_restart else 1] * (len(costs) - 1)
    assert rest and set(rest) == {1}

    def fail(h) -> None:
        raise RuntimeError("HiGHS failed")

    monkeypatch.setattr(lpmod, "run_lp", fail)
    with pytest.raises(RuntimeError):
        lp.solve(costs[0])
    assert int(lp.h.getOptionValue("simplex_strategy")[1]) == 1


@pytest.mark.parametrize("primal_restart", [True, False])
def test_column_generation_solves_by_primal_simplex_after_the_first(case, monkeypatch, primal_restart) -> None:
    """The column-generation master holds every row, so after its first solve each new
    column set or cost vector leaves the basis primal feasible: primal simplex from then
    on, and still the optimum; ``primal_restart=False`` keeps the dual throughout."""

    A, cost, costs, objs = case
    lp = ColumnGenerationLP(A, cost, batch=5, primal_restart=primal_restart)
    used = _strategies_used(monkeypatch)
    for c, obj in zip(costs, objs, strict=True):
        _check(lp.solve(c), A, c, obj, 1e-7)
    assert len(used) > len(costs)  # pricing rounds as well as cost changes
    assert used == [1] + [4 if primal_restart else 1] * (len(used) - 1)


def test_row_column_generation_skips_the_greedy_start_when_given_a_cover(case, monkeypatch) -> None:
    """Columns that cover every row make the greedy start redundant: it is not computed.
    Columns that do not still get it, so the master is feasible for every row set."""
    import gasbench.planners.lp as lpmod

    A, cost, costs, objs = case
    calls = []
    real = lpmod._greedy_core
    monkeypatch.setattr(lpmod, "_greedy_core", lambda *a: calls.append(1) or real(*a))
    lp = RowColumnGenerationLP(A, cost, cols=np.arange(A.shape[1]))
    assert calls == []
    _check(lp.solve(costs[0]), A, costs[0], objs[0], 1e-7)
    partial = RowColumnGenerationLP(A, cost, cols=np.array([0, 0, 1]))
    assert calls == [1] and {0, 1} <= set(partial.cols)
    _check(partial.solve(costs[0]), A, costs[0], objs[0], 1e-7)


def test_row_column_generation_deterministic(case) -> None:
    A, cost, costs, _ = case
    xs = [[RowColumnGenerationLP(A, cost).solve(c) for c in costs[:2]] for _ in range(2)]
    for a, b in zip(*xs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_cvxpy_lp_matches_full(case) -> None:
    A, cost, costs, objs = case
    lp = CvxpyLP(A, cost, "HIGHS")
    for c, obj in zip(costs[:2], objs[:2], strict=True):
        _check(lp.solve(c), A, c, obj, 1e-6)


def test_an_lp_that_does_not_solve_is_an_error_naming_highs_status() -> None:
    """A cell no column sees makes the LP infeasible: an error, not a silent x."""
    from gasbench.errors import GasbenchError
    from gasbench.planners.lp import highs, pass_cover_model, run_lp

    h = highs()
    pass_cover_model(h, sp.csc_matrix(np.array([[1, 1], [0, 0]], dtype=bool)), np.ones(2), integer=False)
    with pytest.raises(GasbenchError, match=r"conv-SPP LP did not solve \(HiGHS: Infeasible\)"):
        run_lp(h)


def test_cover_mip_keeps_its_start_as_the_incumbent_at_a_node_limit_of_zero() -> None:
    """A node limit of 0 stops HiGHS before it finds a cover of its own on this map: the
    start is the incumbent returned (conv-SPP's support ILP relies on it, see
    ``_support_ilp``); without a start there is none."""
    from gasbench.grid import random_map
    from gasbench.planners.greedy import greedy_core
    from gasbench.planners.lp import cover_mip

    V = build_candidates(random_map(12, 0.1, seed=0), SensorGeometry(4, 6, math.radians(90))).V
    A = sp.csc_matrix(V)
    cost = np.ones(A.shape[1])
    start = np.zeros(A.shape[1])
    start[greedy_core(sp.csr_matrix(A.T), cost, np.zeros(A.shape[0], dtype=bool))] = 1.0
    x, obj, _, status, nodes = cover_mip(A, cost, 20, start=start, node_limit=0)
    assert status == "Solution limit reached" and nodes == 0
    assert x is not None and np.array_equal(x > 0.5, start > 0.5) and obj == start.sum() == 11
    assert cover_mip(A, cost, 20, node_limit=0)[0] is None


@pytest.mark.parametrize("cls", [ColumnGenerationLP, RowColumnGenerationLP])
def test_generation_lps_take_a_column_that_prices_out_by_a_hair(cls) -> None:
    """Built for costs under which greedy starts from columns 0 and 1, re-solved with
    costs under which column 2 (both cells) is cheaper by 1e-4: the duals price it at
    -1e-4, it joins the master and the LP optimum is 2 - 1e-4, as the full LP's."""
    A = sp.csc_matrix(np.array([[1, 0, 1], [0, 1, 1]], dtype=bool))
    lp = cls(A, np.array([1.0, 1.0, 3.0]))
    c = np.array([1.0, 1.0, 2.0 - 1e-4])
    full = FullHighsLP(A, c)
    expected = float(c @ full.solve(c))
    assert expected == pytest.approx(2.0 - 1e-4, abs=1e-12)
    _check(lp.solve(c), A, c, expected, 1e-9)
