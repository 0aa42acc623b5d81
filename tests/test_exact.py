"""solve_exact: optimal against brute force on tiny maps, honest flags, time limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

from gasbench.candidates import SensorGeometry, build_candidates
from gasbench.errors import InfeasibleError
from gasbench.grid import random_map, three_by_three_maps
from gasbench.planners.exact import ExactResult, integer_scale, solve_exact


def brute_force(V: sp.spmatrix, cost: np.ndarray) -> float:
    """Minimum cover cost by depth-first search on the rarest uncovered cell.

    Columns are bits of Python ints; the prune is a packing bound: cells whose
    candidate sets are pairwise disjoint each need their own cheapest candidate.
    """
    masks = [sum(1 << j for j in r) for r in sp.csr_matrix(V).tolil().rows]
    cheapest = [min(cost[j] for j in r) for r in sp.csr_matrix(V).tolil().rows]
    best = [math.inf]

    def dfs(spent: float, sel: int) -> None:
        open_rows = sorted((i for i, m in enumerate(masks) if not m & sel), key=lambda i: masks[i].bit_count())
        if not open_rows:
            best[0] = min(best[0], spent)
            return
        used, lb = 0, 0.0
        for i in open_rows:
            if not masks[i] & used:
                used |= masks[i]
                lb += cheapest[i]
        if spent + lb >= best[0] - 1e-12:
            return
        m = masks[open_rows[0]]
        cols = [j for j in range(m.bit_length()) if m >> j & 1]
        for j in sorted(cols, key=lambda j: cost[j]):
            dfs(spent + cost[j], sel | (1 << j))

    dfs(0.0, 0)
    return best[0]


def is_cover(V: sp.spmatrix, sel: np.ndarray) -> bool:
    V = sp.csr_matrix(V)
    return bool(sel.size and (np.asarray(V[:, sel].sum(axis=1)).ravel() > 0).all())


def tiny_instances() -> list[tuple[str, sp.csr_matrix]]:
    out = []
    for name, g in three_by_three_maps().items():
        for n_h, r, fov in [(4, 2, 90), (4, 1.5, 180), (1, 2, 360)]:
            geometry = SensorGeometry(n_h, r, math.radians(fov))
            out.append((f"3x3-{name}-{n_h}-{r}-{fov}", build_candidates(g, geometry).V))
    for n, seed in [(4, 0), (4, 1), (5, 0), (5, 1), (5, 2)]:
        g = random_map(n, 0.15, seed=seed)
        out.append((f"{n}x{n}-{seed}", build_candidates(g, SensorGeometry(4, 2, math.radians(90))).V))
    return out


@pytest.mark.parametrize(("name", "V"), tiny_instances(), ids=[n for n, _ in tiny_instances()])
def test_unit_costs_match_brute_force(name: str, V: sp.csr_matrix) -> None:
    cost = np.ones(V.shape[1])
    res = solve_exact(V, cost, time_limit=20)
    assert isinstance(res, ExactResult)
    assert is_cover(V, res.selected)
    assert res.selected.dtype == np.int64 and np.all(np.diff(res.selected) > 0)
    opt = brute_force(V, cost)
    assert res.optimal and res.status == "optimal"
    assert res.objective == pytest.approx(opt)
    assert res.bound <= opt + 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_weighted_costs_match_brute_force(seed: int) -> None:
    g = random_map(4, 0.1, seed=seed)
    V = build_candidates(g, SensorGeometry(4, 2, math.radians(90))).V
    rng = np.random.default_rng(seed)
    for cost in (rng.integers(1, 5, V.shape[1]).astype(float) * 0.5, rng.uniform(0.5, 2.0, V.shape[1])):
        res = solve_exact(V, cost, time_limit=20)
        opt = brute_force(V, cost)
        assert is_cover(V, res.selected)
        assert res.optimal
        assert res.objective == pytest.approx(opt, rel=1e-9)
        assert res.bound <= opt * (1 + 1e-9)


def test_tiny_costs_keep_the_optimality_claim_honest() -> None:
    # sensing times of order 1e-7 s (not multiples of one unit): no tolerance may pass a
    # worse cover for optimal
    rng = np.random.default_rng(0)
    for _ in range(40):
        A = rng.random((10, 14)) < 0.3
        A[np.arange(10), rng.integers(0, 14, 10)] = True
        V = sp.csr_matrix(A)
        cost = (1 + rng.random(14)) * 1e-7 * np.pi
        res = solve_exact(V, cost, time_limit=20)
        assert is_cover(V, res.selected) and res.optimal
        assert res.objective == pytest.approx(brute_force(V, cost), rel=1e-9)
        assert res.bound <= res.objective


def test_warm_start_invalid_or_partial_is_completed() -> None:
    V = build_candidates(random_map(5, 0.1, seed=4), SensorGeometry(4, 2, math.radians(90))).V
    cost = np.ones(V.shape[1])
    opt = brute_force(V, cost)
    for ws in (np.array([0]), np.arange(V.shape[1]), np.array([], dtype=np.int64)):
        res = solve_exact(V, cost, warm_start=ws)
        assert is_cover(V, res.selected) and res.optimal and res.objective == opt


def test_time_limit_returns_incumbent_and_bound() -> None:
    g = random_map(26, 0.1, seed=3)
    V = build_candidates(g, SensorGeometry(4, 15, math.radians(90))).V
    cost = np.ones(V.shape[1])
    res = solve_exact(V, cost, time_limit=3.0)
    assert is_cover(V, res.selected)
    assert not res.optimal and res.status == "time_limit"
    assert 14 <= res.bound < res.objective  # LP bound 14.15, rounded up: 15
    assert res.bound == math.floor(res.bound)


def test_gap_stop_is_not_called_optimal() -> None:
    g = random_map(12, 0.1, seed=0)
    V = build_candidates(g, SensorGeometry(4, 6, math.radians(90))).V
    cost = np.ones(V.shape[1])
    res = solve_exact(V, cost, time_limit=20, mip_gap=0.5)
    assert is_cover(V, res.selected)
    # this map's optimum (10) is not proven within a 50 % gap: the stop is a gap stop
    assert res.status == "gap" and not res.optimal
    assert res.gap <= 0.5 + 1e-9 and res.bound < res.objective


def test_uncoverable_cell_raises() -> None:
    V = sp.csr_matrix(np.array([[1, 0], [0, 0]]))
    with pytest.raises(InfeasibleError):
        solve_exact(V, np.ones(2))


def test_integer_scale() -> None:
    assert integer_scale(np.array([1.0, 2.0, 3.0])) == 1.0
    assert integer_scale(np.array([0.5, 1.5])) == 0.5
    q = integer_scale(np.array([0.2, 0.3]))
    assert q is not None and np.allclose(np.array([0.2, 0.3]) / q, np.round(np.array([0.2, 0.3]) / q))
    assert integer_scale(np.array([1.0, math.pi])) is None


@pytest.mark.parametrize(("n", "seed"), [(12, 1), (15, 2)])
def test_weighted_costs_that_branch_match_plain_highs(n: int, seed: int) -> None:
    """Reduced-cost fixing and the reductions keep the optimum: against scipy's milp on the
    whole ILP (HiGHS, no reductions, no fixing), on maps whose weighted costs branch."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    V = build_candidates(random_map(n, 0.1, seed=seed), SensorGeometry(4, 15, math.radians(90))).V
    cost = np.random.default_rng(seed).integers(1, 5, V.shape[1]).astype(float)
    ref = milp(cost, constraints=LinearConstraint(V.astype(float), lb=1), integrality=np.ones_like(cost),
               bounds=Bounds(0, 1))
    res = solve_exact(V, cost, time_limit=30)
    assert ref.status == 0 and res.optimal and is_cover(V, res.selected)
    assert res.objective == pytest.approx(ref.fun, abs=1e-6)


def test_the_warm_start_is_where_the_search_starts() -> None:
    V = build_candidates(random_map(12, 0.1, seed=1), SensorGeometry(4, 15, math.radians(90))).V
    cost = np.random.default_rng(1).integers(1, 5, V.shape[1]).astype(float)
    cold = solve_exact(V, cost, time_limit=30)
    warm = solve_exact(V, cost, time_limit=30, warm_start=cold.selected)
    assert cold.info["start_objective"] > cold.objective  # greedy's start is worse here
    assert warm.info["start_objective"] == pytest.approx(cold.objective)
    assert warm.objective == pytest.approx(cold.objective)


def test_large_costs_off_a_grid_are_not_taken_as_integral() -> None:
    # at 1e9 units a relative tolerance would pass half a unit: 4e8 + 0.6 is no multiple of 0.5
    cost = np.array([4e8 + 0.6, 2e8 + 0.2, 2e8 + 0.3, 1.0])
    assert integer_scale(cost) is None
    V = sp.csr_matrix(np.array([[1, 1, 0, 0], [1, 0, 1, 0], [0, 0, 0, 1]]))
    res = solve_exact(V, cost, warm_start=np.array([0, 3]))
    # the bound is a bound (taken as integral, it was rounded up to 4e8 + 1.6, above the
    # optimum 4e8 + 1.5); [0, 3] is within the relative tolerance 1e-9 of the optimum
    assert res.bound <= 4e8 + 1.5 + 1e-6
    assert res.objective <= (4e8 + 1.5) * (1 + 1e-9)


def test_the_start_is_made_irredundant() -> None:
    """Every candidate as warm start: the start drops each column whose cells others all
    see, dearest first, so what is left is a cover no column of which can go."""
    V = sp.csr_matrix(build_candidates(random_map(5, 0.1, seed=4), SensorGeometry(4, 2, math.radians(90))).V)
    cost = np.ones(V.shape[1])
    res = solve_exact(V, cost, warm_start=np.arange(V.shape[1]))
    # the reduced problem keeps 10 of 92 columns (3 fixed): taking all 10 would be redundant
    assert res.optimal and res.info["reduced_cols"] == 10 and res.info["fixed_by_reduction"] == 3
    assert res.info["start_objective"] == res.objective == 7.0


def test_a_gap_of_one_is_refused() -> None:
    from gasbench.errors import GasbenchError

    with pytest.raises(GasbenchError, match=r"mip_gap must be a number in \[0, 1\), got 1.0"):
        solve_exact(sp.eye(2, format="csr"), np.ones(2), mip_gap=1.0)


def test_an_lp_bound_that_rounds_up_to_the_start_proves_it_without_branching() -> None:
    """Unit costs: the LP bound 6.2 (3 fixed + 3.2) rounds up to 7 configurations, which
    the irredundant greedy start attains: optimal, and HiGHS's branch and bound never runs."""
    V = sp.csr_matrix(build_candidates(random_map(5, 0.1, seed=4), SensorGeometry(4, 2, math.radians(90))).V)
    res = solve_exact(V, np.ones(V.shape[1]))
    assert res.info["lp_bound"] == pytest.approx(6.2) and res.info["start_objective"] == 7.0
    assert res.optimal and res.objective == res.bound == 7.0
    assert "nodes" not in res.info and "highs_status" not in res.info
    # in half-units (cost 0.5 each) it is the same problem, rounded in units of 0.5
    half = solve_exact(V, np.full(V.shape[1], 0.5))
    assert half.optimal and half.objective == 3.5 and "nodes" not in half.info
