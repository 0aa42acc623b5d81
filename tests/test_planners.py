"""Cover planners, reductions, pose graph and tours."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.sparse as sp

from gasbench.candidates import SensorGeometry, build_candidates
from gasbench.errors import GasbenchError, InfeasibleError
from gasbench.grid import from_ascii, random_map, three_by_three_maps
from gasbench.motion import build_pose_graph, forward_step, heading_index, step_time
from gasbench.planners.cover import (
    ConvSPPOptions,
    CoverStatus,
    conv_spp,
    epsilon,
    exact_cover,
    greedy_cover,
    plan_cover,
)
from gasbench.planners.reduce import reduce_cover
from gasbench.planners.tour import (
    exact_tour,
    improve_tour,
    plan_tour,
    repetitive_nearest_neighbour,
    tour_cost,
)


def brute_force_cover(V: sp.spmatrix) -> int:
    """Size of a minimum cover by enumeration (tiny problems only)."""
    M = sp.csc_matrix(V).toarray()
    n = M.shape[1]
    for k in range(1, n + 1):
        for combo in itertools.combinations(range(n), k):
            if M[:, combo].any(axis=1).all():
                return k
    raise AssertionError("no cover")


def problem(n: int, r: float, fov_deg: float, seed: int):
    g = random_map(n, 0.1, seed=seed)
    c = build_candidates(g, SensorGeometry(4, r, math.radians(fov_deg)))
    return c, np.ones(c.n)


def test_epsilon_schedule_eq4():
    assert epsilon(1) == pytest.approx(1 / (math.e - 1))
    assert epsilon(11) == pytest.approx((1 / (math.e - 1)) ** 2)


def test_reweighting_shrinks_the_support():
    """Eq. 3 at work: the re-weighted LPs leave fewer columns above τ than the first LP
    (without re-weighting every LP is the first one again)."""
    c, cost = problem(12, 6, 90, seed=0)
    cover = conv_spp(c.V, cost)
    supports = [t["support"] for t in cover.trace]
    assert cover.info["support"] == supports[-1] < supports[1] < supports[0]
    assert [t["eps"] for t in cover.trace] == [epsilon(k) for k in range(1, len(cover.trace) + 1)]
    assert c.covers_all(cover.selected)


def test_planners_read_a_stored_zero_as_no_visibility_and_leave_v_as_it_was():
    # cell 1 is seen only by candidate 1; the stored 0 at (1, 0) is no visibility
    V = sp.csr_matrix((np.array([1, 0, 1], dtype=np.int8), np.array([0, 0, 1]), np.array([0, 1, 3])), shape=(2, 2))
    before = [a.copy() for a in (V.indptr, V.indices, V.data)]
    for planner in ("greedy", "conv-spp", "exact"):
        cover = plan_cover(V, np.ones(2), planner)
        assert cover.selected.tolist() == [0, 1], planner
        assert all(np.array_equal(a, b) for a, b in zip(before, (V.indptr, V.indices, V.data), strict=True))
    reduce_cover(V, np.ones(2))
    assert all(np.array_equal(a, b) for a, b in zip(before, (V.indptr, V.indices, V.data), strict=True))
    # duplicate entries are one visibility
    c, cost = problem(8, 4, 90, seed=0)
    twice = sp.csr_matrix((np.ones(2 * c.V.nnz, dtype=bool), np.concatenate([c.V.indices, c.V.indices]),
                           2 * c.V.indptr), shape=c.V.shape)
    twice.indices = np.concatenate([c.V.indices[c.V.indptr[i]:c.V.indptr[i + 1]].repeat(2)
                                    for i in range(c.V.shape[0])])
    assert not twice.has_canonical_format or twice.nnz == 2 * c.V.nnz
    for planner in ("greedy", "conv-spp", "exact"):
        assert plan_cover(twice, cost, planner).objective == plan_cover(c.V, cost, planner).objective, planner


def test_greedy_does_not_depend_on_the_unit_of_time():
    c, _ = problem(12, 6, 90, seed=0)
    cost = np.random.default_rng(0).uniform(1.0, 3.0, c.n)
    picks = {tuple(greedy_cover(c.V, cost * scale).selected) for scale in (1e-13, 1e-6, 1.0, 1e6)}
    assert len(picks) == 1


def test_greedy_breaks_ties_by_the_lowest_index():
    # every candidate sees two cells at the same cost: ties everywhere
    V = sp.csr_matrix(np.array([[1, 0, 1, 0], [1, 0, 0, 1], [0, 1, 1, 0], [0, 1, 0, 1]]))
    assert greedy_cover(V, np.ones(4)).selected.tolist() == [0, 1]


def test_exact_checks_its_time_limit_and_gap():
    c, cost = problem(5, 3, 90, seed=0)
    for kw, message in (({"time_limit": math.nan}, "time_limit must be a finite number of seconds > 0, got nan"),
                        ({"time_limit": -1.0}, "time_limit must be a finite number"),
                        ({"time_limit": 10**400}, "time_limit must be a finite number"),  # no OverflowError
                        ({"mip_gap": 1.5}, r"mip_gap must be a number in \[0, 1\), got 1.5"),
                        ({"mip_gap": math.nan}, "mip_gap must be a number in")):
        with pytest.raises(GasbenchError, match=message):
            plan_cover(c.V, cost, "exact", **kw)
    from gasbench.planners.exact import solve_exact

    with pytest.raises(GasbenchError, match="time_limit must be a finite number"):
        solve_exact(c.V, cost, time_limit=math.nan)  # the solver itself, for library callers
    # numpy numbers are numbers
    assert plan_cover(c.V, cost, "exact", time_limit=np.float32(20), mip_gap=np.int64(0)).status == "optimal"


@pytest.mark.parametrize("solver", ["SCS", "CLARABEL"])
def test_the_cvxpy_backends_bound_is_certified_by_its_duals(solver):
    """An interior-point LP's primal value lies above the LP optimum; its reported lower
    bound must still be one (on these maps the primal was up to 1e-5 above the optimum)."""
    for n, seed in ((3, 1), (6, 0), (6, 2), (8, 1)):
        c, cost = problem(n, 15, 180, seed=seed)
        opt = plan_cover(c.V, cost, "exact").objective
        cover = conv_spp(c.V, cost, ConvSPPOptions(backend="cvxpy", cvxpy_solver=solver))
        assert cover.lower_bound <= opt, (n, seed)


@pytest.mark.parametrize("name", ["corner", "edge", "centre"])
def test_three_by_three_maps_against_brute_force(name):
    g = three_by_three_maps()[name]
    for fov in (90, 180):
        c = build_candidates(g, SensorGeometry(4, 3, math.radians(fov)))
        best = brute_force_cover(c.V)
        ex = exact_cover(c.V, np.ones(c.n))
        assert ex.status == CoverStatus.OPTIMAL and ex.n_selected == best
        assert c.covers_all(ex.selected)


@pytest.mark.parametrize("seed", range(3))
def test_exact_matches_brute_force_on_small_maps(seed):
    g = random_map(4, 0.15, seed=seed)
    c = build_candidates(g, SensorGeometry(4, 2, math.radians(90)))
    assert exact_cover(c.V, np.ones(c.n)).n_selected == brute_force_cover(c.V)


@pytest.mark.parametrize("weighted", [False, True], ids=["unit", "weighted"])
def test_reductions_keep_the_optimum(weighted):
    """Row and column dominance are exact: the reduced ILP has the raw ILP's optimum, with
    unit costs and with unequal ones (a dominated column may only go if it costs as much)."""
    c, cost = problem(12, 6, 90, seed=4) if not weighted else problem(9, 5, 90, seed=4)
    if weighted:
        # a sector's time grows with the cells it sees: a subset sector is the cheaper one
        cost = 1.0 + np.diff(sp.csc_matrix(c.V).indptr) / 4.0
    red = reduce_cover(c.V, cost)
    assert red.A.shape[0] <= c.n_free and red.A.shape[1] < c.n
    full = exact_cover(c.V, cost)
    # the ILP on the reduced problem (through exact_cover) and a check on the raw model
    from gasbench.planners.lp import solve_ilp

    _, obj, _, status = solve_ilp(sp.csc_matrix(c.V), cost, time_limit=60)
    assert status == "Optimal" and full.objective == pytest.approx(obj)



def test_reductions_keep_the_optimum_of_small_problems_with_equal_rows_and_columns():
    """Against enumeration: the reduced problem's optimum plus the fixed columns is the
    raw optimum, and it covers every cell, where equal rows (cells seen by the same
    candidates) and equal columns of equal cost each keep one of theirs."""
    def cheapest(M: np.ndarray, cost: np.ndarray) -> tuple[float, tuple[int, ...]]:
        best = (math.inf, ())
        for k in range(M.shape[1] + 1):
            for combo in itertools.combinations(range(M.shape[1]), k):
                if M[:, list(combo)].any(axis=1).all() and cost[list(combo)].sum() < best[0] - 1e-9:
                    best = (float(cost[list(combo)].sum()), combo)
        return best

    rng = np.random.default_rng(7)
    for _ in range(150):
        M = rng.random((5, 5)) < 0.35
        M[np.arange(5), rng.integers(0, 5, 5)] = True  # every cell seen
        M = np.vstack([M, M[rng.integers(0, 5, 2)]])[:, [0, 1, 2, 3, 4, *rng.integers(0, 5, 2)]]
        cost = rng.choice([1.0, 2.0], size=M.shape[1])
        red = reduce_cover(sp.csr_matrix(M), cost)
        A = red.A.toarray()
        obj, combo = cheapest(A, red.cost)
        x = np.zeros(A.shape[1])
        x[list(combo)] = 1
        chosen = red.expand(x)
        assert M[:, chosen].any(axis=1).all(), M.astype(int)
        assert obj + red.fixed_cost == pytest.approx(cheapest(M, cost)[0]) == pytest.approx(cost[chosen].sum())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_support_ilp_reduction_keeps_the_support_optimum(seed):
    """conv-SPP's last step reduces the support ILP before HiGHS; with the same columns
    forced in, it must reach the optimum of the unreduced ILP on that support."""
    from gasbench.planners.cover import _support_ilp
    from gasbench.planners.lp import solve_ilp

    c, cost = problem(18, 8, 90, seed)
    rng = np.random.default_rng(seed)
    A = sp.csc_matrix(c.V)
    support = np.sort(rng.choice(c.n, size=c.n // 3, replace=False))
    A_s = A[:, support]
    # complete the support so it covers every cell, as conv-SPP's supports do
    missing = np.diff(A_s.tocsr().indptr) == 0
    if missing.any():
        extra = np.unique(sp.csr_matrix(A)[np.flatnonzero(missing)].indices)
        support = np.union1d(support, extra)
        A_s = A[:, support]
    fix = np.sort(rng.choice(support.size, size=3, replace=False))
    chosen, status, sizes = _support_ilp(A_s, cost[support], fix, time_limit=60)
    assert status == "Optimal" and sizes["rows"] < A.shape[0]
    assert set(fix.tolist()) <= set(chosen.tolist())
    assert (np.asarray(A_s[:, chosen].sum(axis=1)).ravel() > 0).all()  # a cover
    _, obj, _, st = solve_ilp(A_s, cost[support], 60, fixed_ones=fix)
    assert st == "Optimal" and chosen.size == pytest.approx(obj)


@pytest.mark.parametrize(("n", "r", "fov", "seed"), [(10, 15, 180, 0), (15, 15, 90, 1), (20, 15, 180, 2),
                                                     pytest.param(26, 30, 180, 1, marks=pytest.mark.slow)])
def test_bound_exact_convspp_greedy_order(n, r, fov, seed):
    c, cost = problem(n, r, fov, seed)
    cs = conv_spp(c.V, cost)
    # The limit is a safety net, not a speed assertion: single-threaded HiGHS is
    # deterministic, and 26 x 26 (seed 1) proves 13 in 5202 nodes, 60-90 s when the
    # machine is quiet but past 120 s when other jobs share its cores.
    ex = exact_cover(c.V, cost, time_limit=900, warm_start=cs.selected)
    gr = greedy_cover(c.V, cost)
    for cov in (cs, ex, gr):
        assert c.covers_all(cov.selected), cov.planner
        assert cov.objective == pytest.approx(cost[cov.selected].sum())
    assert ex.status == CoverStatus.OPTIMAL
    assert math.ceil(cs.lower_bound - 1e-6) <= ex.n_selected <= cs.n_selected <= gr.n_selected
    assert cs.n_selected - ex.n_selected <= 2  # the paper's claim
    assert gr.lower_bound <= ex.objective  # greedy's bound is a bound
    assert cs.trace and cs.trace[0]["lp_objective"] == pytest.approx(cs.lower_bound)
    assert [t["k"] for t in cs.trace] == list(range(1, len(cs.trace) + 1))


def test_support_ilp_node_limit_stops_the_proof_and_keeps_a_cover():
    """conv-SPP's final ILP stops at ``ilp_node_limit`` with its incumbent, a valid cover,
    and says so; ``None`` proves the support optimum.  Where it stops counts nodes, not
    seconds, so two runs agree on any machine."""
    c, cost = problem(20, 15, 180, seed=2)  # a support ILP that needs several nodes
    proven = conv_spp(c.V, cost, ConvSPPOptions(ilp_node_limit=None))
    sup = proven.info["support_ilp"]
    assert proven.info["support_ilp_status"] == "Optimal" and sup["nodes"] > 1
    assert sup["bound"] == pytest.approx(sup["objective"]) == pytest.approx(proven.objective)
    cut = conv_spp(c.V, cost, ConvSPPOptions(ilp_node_limit=1))
    again = conv_spp(c.V, cost, ConvSPPOptions(ilp_node_limit=1))
    assert cut.info["support_ilp_status"] == "Solution limit reached"
    assert cut.info["support_ilp"]["nodes"] <= 1
    assert cut.info["support_ilp"]["bound"] < cut.info["support_ilp"]["objective"]  # not proven
    assert c.covers_all(cut.selected) and cut.status != CoverStatus.REPAIRED
    assert cut.objective >= proven.objective
    assert np.array_equal(cut.selected, again.selected)
    default = conv_spp(c.V, cost)
    assert default.info["support_ilp_status"] == "Optimal" and np.array_equal(default.selected, proven.selected)


@pytest.mark.parametrize(("n", "r", "fov", "seed"), [(20, 15, 180, 5), (20, 30, 90, 3)])
def test_conv_spp_does_not_depend_on_the_unit_of_time(n, r, fov, seed):
    """Sensing times in seconds (18 s per configuration, as a 180° sweep at 10°/s) or in
    units of one configuration are the same problem and give the same plan.  Before the
    solvers saw normalised costs, map (20, 15, 180°, 5) gave 8 configurations in
    seconds and 9 in units: the degenerate LPs ended at other optima."""
    c, _ = problem(n, r, fov, seed)
    unit = conv_spp(c.V, np.ones(c.n))
    for t in (18.0, 9.0, 1e-3, 1e4):
        timed = conv_spp(c.V, np.full(c.n, t))
        assert np.array_equal(timed.selected, unit.selected), t
        assert timed.objective == pytest.approx(t * unit.objective)
        assert timed.lower_bound == pytest.approx(t * unit.lower_bound)
        assert timed.status == unit.status
        for key in ("objective", "bound"):
            assert timed.info["support_ilp"][key] == pytest.approx(t * unit.info["support_ilp"][key])
        for key in ("lp_objective", "weighted_objective"):
            assert [k[key] for k in timed.trace] == pytest.approx([t * k[key] for k in unit.trace])
    # the optimality check is scale-free too: 1e-10 s per configuration is no reason to
    # call a cover optimal (it did, at random costs, with an 11 % gap)
    rng = np.random.default_rng(1)
    costs = rng.uniform(1.0, 2.0, c.n)
    statuses = {conv_spp(c.V, costs * t).status for t in (1.0, 1e-6, 1e-10, 1e6)}
    assert len(statuses) == 1


@pytest.mark.parametrize(("option", "value", "allowed"), [
    ("ilp_node_limit", -1, "None or an integer in [0, 2147483647]"),
    ("ilp_node_limit", 2.5, "None or an integer in [0, 2147483647]"),
    ("ilp_node_limit", 2**31, "None or an integer in [0, 2147483647]"),
    ("max_iterations", 0, "an integer >= 1"),
    ("patience", True, "an integer >= 1"),
    ("support_target", "x", "an integer >= 0"),
    ("tau", float("nan"), "a number in (0, 1)"),
    ("tau", 2.0, "a number in (0, 1)"),
    ("fix_threshold", "x", "None or a number in (0, 1]"),
    ("ilp_time_limit", 0.0, "a number of seconds > 0 (inf for none)"),
    ("cvxpy_solver", None, "a cvxpy solver name"),
])
def test_bad_conv_spp_options_are_named(option, value, allowed):
    V = sp.csr_matrix(np.array([[1, 0], [1, 1]], dtype=bool))
    with pytest.raises(GasbenchError) as info:
        plan_cover(V, np.ones(2), "conv-spp", **{option: value})
    assert str(info.value).startswith(f"conv-spp option {option}={value!r}; allowed: {allowed}"), str(info.value)


def test_good_conv_spp_options_are_taken():
    """Each reaches HiGHS: this map leaves a support ILP of several nodes (see above)."""
    assert ConvSPPOptions().ilp_node_limit == 1000
    c, cost = problem(20, 15, 180, seed=2)
    for kw in ({"ilp_node_limit": None}, {"ilp_node_limit": 0}, {"ilp_node_limit": np.int64(5)},
               {"ilp_time_limit": np.float32(5)}, {"ilp_time_limit": math.inf}, {"max_iterations": np.int32(3)},
               {"fix_threshold": None}, {"tau": 0.5}):
        cover = plan_cover(c.V, cost, "conv-spp", **kw)
        assert c.covers_all(cover.selected), kw
        if "ilp_node_limit" in kw or "ilp_time_limit" in kw:
            assert cover.info["support_ilp"]["rows"] > 0, kw  # HiGHS ran with it


def test_support_ilp_counts_fixed_and_reduced_columns_in_its_objective():
    """Column 0 is forced in; column 1 is the only one seeing cell 2, so the reductions fix
    it; of the rest, column 4 (1.5 s) beats 2 + 3 (2 s).  Objective and bound are in the
    costs' units and include every fixed column: 2 + 3 + 1.5 s."""
    from gasbench.planners.cover import _support_ilp

    A = sp.csc_matrix(np.array([[1, 0, 0, 0, 0],
                                [1, 0, 0, 0, 0],
                                [0, 1, 0, 0, 0],
                                [0, 0, 1, 0, 1],
                                [0, 0, 0, 1, 1]], dtype=bool))
    cost = np.array([2.0, 3.0, 1.0, 1.0, 1.5])
    for limit in (None, 0, 1000):
        chosen, status, details = _support_ilp(A, cost, np.array([0]), time_limit=10, node_limit=limit)
        assert chosen.tolist() == [0, 1, 4] and status == "Optimal", limit
        assert details["objective"] == pytest.approx(6.5) and details["bound"] == pytest.approx(6.5)
    chosen, status, details = _support_ilp(A, cost, np.array([0, 1, 4]), time_limit=10)  # the fixed cover it all
    assert chosen.tolist() == [0, 1, 4] and details["objective"] == details["bound"] == pytest.approx(6.5)
    chosen, status, details = _support_ilp(A[:, :2], cost[:2], np.array([0]), time_limit=10)
    assert chosen.size == 0 and status == "support misses cells"
    assert set(details) == {"rows", "cols", "nodes", "bound", "objective"}


def test_lp_backends_agree():
    c, cost = problem(12, 8, 180, seed=2)
    a = conv_spp(c.V, cost, ConvSPPOptions(backend="highs"))
    b = conv_spp(c.V, cost, ConvSPPOptions(backend="cvxpy", cvxpy_solver="HIGHS"))
    f = conv_spp(c.V, cost, ConvSPPOptions(backend="highs-full"))
    assert a.lower_bound == pytest.approx(b.lower_bound, rel=1e-6)
    assert a.lower_bound == pytest.approx(f.lower_bound, rel=1e-6)
    assert abs(a.n_selected - b.n_selected) <= 1
    assert c.covers_all(b.selected)


def test_unequal_costs_are_respected():
    c, _ = problem(8, 4, 90, seed=0)
    cost = np.where(c.heading == 0, 1.0, 5.0)  # east-facing configurations are cheap
    ex = exact_cover(c.V, cost)
    gr = greedy_cover(c.V, cost)
    assert ex.objective <= gr.objective
    assert (c.heading[ex.selected] == 0).mean() > 0.5


def test_cell_seen_by_nobody_is_named():
    V = sp.csr_matrix(np.array([[1, 0], [0, 0], [1, 1]], dtype=bool))
    for planner in ("conv-spp", "exact", "greedy"):
        with pytest.raises(InfeasibleError, match=r"1 free cell\(s\) seen by no candidate"):
            plan_cover(V, np.ones(2), planner)


def test_greedy_ranks_by_cells_per_second():
    # candidate 0 sees all three cells but costs 10 s; 1 and 2 see two and one for 1 s
    V = sp.csr_matrix(np.array([[1, 1, 0], [1, 1, 0], [1, 0, 1]], dtype=bool))
    assert greedy_cover(V, np.array([10.0, 1.0, 1.0])).selected.tolist() == [1, 2]
    assert greedy_cover(V, np.array([1.0, 1.0, 1.0])).selected.tolist() == [0]


def test_covers_all_says_no_for_a_partial_selection():
    c, _ = problem(8, 4, 90, seed=0)
    assert not c.covers_all(np.array([0])) and c.uncovered(np.array([0])).size > 0
    assert c.covers_all(np.arange(c.n)) and c.uncovered(np.arange(c.n)).size == 0


def test_conv_spp_repairs_a_support_that_misses_cells():
    c, cost = problem(12, 6, 90, seed=3)
    cs = conv_spp(c.V, cost, ConvSPPOptions(tau=0.999, fix_threshold=None))  # a support of near-ones only
    assert cs.status == CoverStatus.REPAIRED and c.covers_all(cs.selected)


def test_the_repair_keeps_what_was_selected_and_completes_it():
    """With reductions first, a support that misses cells still leaves the columns the
    reductions fixed (here the only one seeing some cell): the repair adds greedy picks
    to them, it does not start over without them."""
    c, cost = problem(12, 6, 90, seed=3)
    cs = conv_spp(c.V, cost, ConvSPPOptions(tau=0.999, fix_threshold=None, reduce_rounds=3))
    assert cs.info["fixed_by_reduction"] == 1 and cs.info["support_ilp_status"] == "support misses cells"
    assert cs.status == CoverStatus.REPAIRED and c.covers_all(cs.selected)
    fixed = reduce_cover(c.V, cost / cost.max(), max_rounds=3).fixed
    assert set(fixed.tolist()) <= set(cs.selected.tolist())


def test_zero_sensing_time_is_an_optimal_zero_cost_plan():
    c, _ = problem(8, 4, 90, seed=0)
    for planner in ("conv-spp", "exact", "greedy"):
        cover = plan_cover(c.V, np.zeros(c.n), planner)
        assert c.covers_all(cover.selected) and cover.objective == 0.0
        assert cover.status != CoverStatus.REPAIRED
    assert plan_cover(c.V, np.zeros(c.n), "conv-spp").status == CoverStatus.OPTIMAL


@pytest.mark.parametrize(("cost", "says"), [
    (np.ones(3), r"cost has shape \(3,\); expected \(2,\)"),
    (np.array([1.0, -2.0]), r"cost of candidate 1 is -2.0; costs must be finite and >= 0"),
    (np.array([np.nan, 1.0]), r"cost of candidate 0 is nan"),
])
def test_bad_costs_are_named(cost, says):
    V = sp.csr_matrix(np.array([[1, 0], [1, 1]], dtype=bool))
    for planner in ("conv-spp", "exact", "greedy"):
        with pytest.raises(GasbenchError, match=says):
            plan_cover(V, cost, planner)


def test_unknown_planner_options_are_named():
    V = sp.eye(2, format="csr")
    with pytest.raises(GasbenchError, match=r"exact: unknown option\(s\) \['timelimit'\]; allowed: \['time_limit'"):
        plan_cover(V, np.ones(2), "exact", timelimit=5)
    with pytest.raises(GasbenchError, match=r"greedy: unknown option\(s\) \['time_limit'\]; allowed: \[\]"):
        plan_cover(V, np.ones(2), "greedy", time_limit=5)


def test_unknown_lp_backend_lists_the_allowed_ones():
    with pytest.raises(GasbenchError, match=r"unknown LP backend 'higs'; allowed: highs, "):
        plan_cover(sp.eye(2, format="csr"), np.ones(2), "conv-spp", backend="higs")


def test_unknown_planner_name():
    with pytest.raises(GasbenchError, match="did you mean 'greedy'"):
        plan_cover(sp.eye(2, format="csr"), np.ones(2), "greddy")


def test_exact_time_limit_reports_incumbent_and_bound():
    c, cost = problem(26, 15, 90, seed=3)  # not proven in 3 s: LP bound 18, incumbent 22
    ex = exact_cover(c.V, cost, time_limit=3.0)
    assert c.covers_all(ex.selected)
    assert ex.status == CoverStatus.TIME_LIMIT
    assert 14 <= ex.lower_bound < ex.objective


# -- pose graph and tours --------------------------------------------------------------

def test_pose_graph_edges_and_costs():
    g = from_ascii("...\n.#.\n...")
    pg = build_pose_graph(g, 4, move_time=1.0, rotate_time=2.0)
    # from the bottom-left cell facing east, one move east; facing north one move north
    idx = {tuple(rc): i for i, rc in enumerate(pg.cells.tolist())}
    a = pg.node(idx[(0, 0)], 0)
    assert pg.edge_cost(a, pg.node(idx[(0, 1)], 0)) == 1.0
    assert pg.edge_cost(a, pg.node(idx[(0, 0)], 1)) == 2.0
    assert pg.edge_cost(a, pg.node(idx[(0, 0)], 3)) == 2.0
    # through the obstacle there is no way: facing north below it to facing north above it
    # goes round, 4 rotations and 4 moves, where an open map takes 2 moves
    below, above = pg.node(idx[(0, 1)], 1), pg.node(idx[(2, 1)], 1)
    assert pg.shortest([below])[0][0, above] == pytest.approx(4 * 2.0 + 4 * 1.0)
    open_map = build_pose_graph(from_ascii("...\n...\n..."), 4, move_time=1.0, rotate_time=2.0)
    assert open_map.shortest([open_map.node(1, 1)])[0][0, open_map.node(7, 1)] == pytest.approx(2.0)
    dist, pred = pg.shortest([a])
    b = pg.node(idx[(2, 2)], 1)  # top-right, facing north
    path = pg.path(pred[0], a, b)
    assert pg.path_time(path) == pytest.approx(dist[0, b]) == pytest.approx(4 * 1.0 + 1 * 2.0)


def test_pose_graph_diagonals_do_not_cut_corners():
    g = from_ascii("#.\n..")  # row 1 (top): (1, 0) occupied, (1, 1) free
    pg = build_pose_graph(g, 8, 1.0, 1.0)
    idx = {tuple(rc): i for i, rc in enumerate(pg.cells.tolist())}
    with pytest.raises(GasbenchError, match="no pose-graph edge"):  # NE (0,0) -> (1,1) clips (1, 0)'s corner
        pg.edge_cost(pg.node(idx[(0, 0)], 1), pg.node(idx[(1, 1)], 1))
    open_map = build_pose_graph(from_ascii("..\n.."), 8, 1.0, 1.0)
    assert open_map.edge_cost(open_map.node(0, 1), open_map.node(3, 1)) == pytest.approx(math.sqrt(2))


def test_unreachable_cells_are_reported():
    pg = build_pose_graph(from_ascii("...\n..."), 2, 1.0, 1.0)  # east/west only: rows apart
    assert pg.unreachable_cells(0).size == 3


def random_D(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 20, size=(n, 2))
    D = np.linalg.norm(pts[:, None] - pts[None], axis=2) + rng.uniform(0, 3, size=(n, n))
    np.fill_diagonal(D, 0)
    return D


@pytest.mark.parametrize("seed", range(4))
def test_tours_exact_le_improved_le_rnn(seed):
    D = random_D(9, seed)
    rnn = repetitive_nearest_neighbour(D)
    imp = improve_tour(D, rnn)
    ex = exact_tour(D)
    brute = min(tour_cost(D, (0, *p)) for p in itertools.permutations(range(1, 9)))
    assert ex.optimal and ex.cost == pytest.approx(brute)
    assert ex.cost <= tour_cost(D, imp) + 1e-9 <= tour_cost(D, rnn) + 2e-9
    for order in (rnn, imp, list(ex.order)):
        assert order[0] == 0 and sorted(order) == list(range(9))


def test_ilp_tour_matches_held_karp():
    from gasbench.planners.tour import _held_karp, _ilp_tour

    D = random_D(12, 7)
    _, hk_cost = _held_karp(D)
    order, cost, optimal, _ = _ilp_tour(D, 60, improve_tour(D, repetitive_nearest_neighbour(D)))
    assert optimal and cost == pytest.approx(hk_cost)
    assert tour_cost(D, order) == pytest.approx(cost)


def test_exact_tour_proves_long_tours_exactly():
    """Tour times of ~1e4 s over a narrow range: HiGHS's default 1e-4 relative gap would
    stop a few seconds above the optimum and call it optimal, with that as the bound."""
    from gasbench.planners.tour import _held_karp

    rng = np.random.default_rng(5)
    for _ in range(3):  # with the default gap the 2nd and 3rd were 8.3 s and 12.5 s off
        D = rng.uniform(1e4, 1e4 + 50, (15, 15))
        np.fill_diagonal(D, 0.0)
        _, hk_cost = _held_karp(D)
        ex = exact_tour(D, time_limit=120)  # 14 configurations: the ILP, not Held-Karp
        assert ex.optimal and ex.cost == pytest.approx(hk_cost, abs=1e-6)
        assert ex.lower_bound == pytest.approx(hk_cost, abs=1e-6)


def test_an_exact_tour_stopped_by_its_time_limit_says_so():
    from gasbench.planners.tour import _ilp_tour

    D = random_D(40, 3)
    start = repetitive_nearest_neighbour(D)
    _, best, proven, best_bound = _ilp_tour(D, 120, start)  # about 1 s here
    assert proven and best > 0 and best_bound == pytest.approx(best)
    order, cost, optimal, bound = _ilp_tour(D, 0.05, start)  # far too short to prove it
    assert not optimal and tour_cost(D, order) == pytest.approx(cost)
    assert best - 1e-9 <= cost <= tour_cost(D, start) + 1e-9
    assert 0.0 <= bound <= best + 1e-6  # a valid bound, whatever the machine's speed


def test_plan_tour_claims_optimal_only_where_proven():
    for n in (1, 2):  # one tour only
        t = plan_tour(random_D(n, 0))
        assert t.optimal and t.lower_bound == t.cost
    for method in ("rnn", "improved"):
        t = plan_tour(random_D(6, 0), method)
        assert not t.optimal and t.lower_bound == 0.0


def test_improve_tour_turns_a_three_node_tour_round():
    D = np.array([[0.0, 1.0, 10.0], [10.0, 0.0, 1.0], [1.0, 10.0, 0.0]])  # 0 -> 1 -> 2 -> 0 costs 3
    assert improve_tour(D, [0, 2, 1]) == [0, 1, 2]


def test_plan_tour_keeps_a_given_tour_where_it_is_cheaper():
    rng = np.random.default_rng(0)
    for _ in range(200):
        D = random_D(7, int(rng.integers(1 << 30)))
        given = [0, *rng.permutation(np.arange(1, 7)).tolist()]
        t = plan_tour(D, "improved", order=given)
        assert t.cost <= min(tour_cost(D, improve_tour(D, given)), plan_tour(D).cost) + 1e-9
        assert exact_tour(D).cost <= plan_tour(D, "exact", order=given).cost + 1e-9
    # the case a review found: next-best-smell's own order beats the improved rnn tour
    from gasbench.pipeline import load_problem, plan_scenario
    from gasbench.scenario import load_scenario

    s = load_scenario("random-12-s2")
    res = plan_scenario(s, "next-best-smell", problem=load_problem(s))
    assert res.plan.mission_time_s <= res.cover.info["online_mission_time_s"] == 134.0
    with pytest.raises(GasbenchError, match="a given tour must visit"):
        plan_tour(random_D(4, 0), order=[1, 0, 2, 3])
    # a tie goes to rnn's: on symmetric costs a tour and its reverse are equally long
    pts = np.random.default_rng(5).uniform(0, 20, size=(8, 2))
    D = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    own = plan_tour(D)
    reverse = [0, *own.order[1:][::-1]]
    assert tour_cost(D, reverse) == pytest.approx(own.cost) and list(own.order) != reverse
    assert plan_tour(D, "improved", order=reverse).order == own.order
    # beyond Held-Karp the exact ILP starts from the given tour: given the optimum and no
    # time to search, it still returns it
    D = random_D(40, 3)
    best = exact_tour(D, time_limit=120)
    assert best.optimal and best.cost < plan_tour(D).cost - 1e-6
    assert plan_tour(D, "exact", time_limit=0.05, order=list(best.order)).cost == pytest.approx(best.cost)


def test_the_tour_stage_uses_only_an_own_order_that_visits_the_selection():
    import dataclasses

    from gasbench.pipeline import _own_order, load_problem
    from gasbench.planners.zoo import select
    from gasbench.scenario import load_scenario

    cover = select(load_problem(load_scenario("random-12-s2")), "next-best-smell")
    nodes = np.concatenate([[0], cover.selected])
    own = cover.info["order"]
    assert _own_order(cover, nodes) == [0, *(1 + cover.selected.tolist().index(c) for c in own)]
    for other in ([*own, own[0]], own[1:], [*own[:-1], int(cover.selected.max()) + 1]):
        odd = dataclasses.replace(cover, info={**cover.info, "order": other})
        expected = [0, *(1 + cover.selected.tolist().index(c) for c in own)] if other == [*own, own[0]] else None
        assert _own_order(odd, nodes) == expected  # a repeat is dropped; a missing or foreign one: no order


def test_improve_tour_ends_at_a_local_optimum():
    D = random_D(60, 4)
    once = improve_tour(D, list(range(60)))  # a poor start needs hundreds of moves
    assert tour_cost(D, improve_tour(D, once)) == pytest.approx(tour_cost(D, once), abs=1e-9)
    assert tour_cost(D, improve_tour(D, list(range(60)), max_passes=5)) > tour_cost(D, once)
    # no reversal of a stretch (2-opt) and no move of a 1-3 node segment (Or-opt) helps
    D = random_D(40, 1)
    t = improve_tour(D, list(range(40)))
    best = tour_cost(D, t)
    assert t[0] == 0 and sorted(t) == list(range(40))
    for i in range(1, 40):
        for j in range(i + 1, 40):
            assert tour_cost(D, t[:i] + t[i:j + 1][::-1] + t[j + 1:]) >= best - 1e-9
    for length in (1, 2, 3):
        for i in range(1, 40 - length + 1):
            seg, rest = t[i:i + length], t[:i] + t[i + length:]
            for j in range(1, len(rest) + 1):
                assert tour_cost(D, rest[:j] + seg + rest[j:]) >= best - 1e-9


def test_every_pass_of_the_local_search_improves_an_asymmetric_tour():
    """One pass is one move, and each shortens the tour it is applied to: an Or-opt move of
    a 2-3 node segment keeps its direction, a 2-opt move counts the reversed stretch's own
    costs (here D[i, j] and D[j, i] differ by up to 3 s)."""
    for seed in range(3):
        D = random_D(30, seed)
        t = list(range(30))
        while True:
            nxt = improve_tour(D, t, max_passes=1)
            assert nxt[0] == 0 and sorted(nxt) == list(range(30))
            if nxt == t:
                break
            assert tour_cost(D, nxt) < tour_cost(D, t) - 1e-9
            t = nxt
        assert t == improve_tour(D, list(range(30)))


def test_improve_tour_leaves_no_improving_move_on_small_tours():
    """On small tours the moves that reach the closing leg matter most: reversing
    everything after node 0 (2-opt to the last node) turns an asymmetric tour round."""
    for n in (6, 8):
        for seed in range(10):
            D = random_D(n, seed)
            t = improve_tour(D, list(range(n)), max_passes=10_000)  # a cap: a broken move fails
            best = tour_cost(D, t)
            for i in range(1, n):
                for j in range(i + 1, n):
                    assert tour_cost(D, t[:i] + t[i:j + 1][::-1] + t[j + 1:]) >= best - 1e-9, (n, seed, i, j)
            for length in (1, 2, 3):
                for i in range(1, n - length + 1):
                    seg, rest = t[i:i + length], t[:i] + t[i + length:]
                    for j in range(1, len(rest) + 1):
                        assert tour_cost(D, rest[:j] + seg + rest[j:]) >= best - 1e-9, (n, seed, length, i, j)


def test_repetitive_nearest_neighbour_tries_every_start():
    D = random_D(9, 0)

    def nearest_neighbour_from(s):
        order, left = [s], set(range(9)) - {s}
        while left:
            order.append(min(left, key=lambda j: (D[order[-1], j], j)))
            left.remove(order[-1])
        return tour_cost(D, order)  # a cycle: its cost does not depend on where it starts

    t = repetitive_nearest_neighbour(D)
    assert t[0] == 0 and tour_cost(D, t) == pytest.approx(min(nearest_neighbour_from(s) for s in range(9)))
    # whole-second times tie: of equally cheap tours the one from the lowest start is kept
    # (here start 0's; start 1's, 0 -> 2 -> 5 -> 3 -> 1 -> 4 once at 0, costs as much)
    D = np.array([[0, 1, 1, 3, 1, 1], [2, 0, 2, 3, 1, 2], [2, 2, 0, 2, 1, 1], [2, 2, 3, 0, 3, 1],
                  [1, 1, 2, 1, 0, 3], [3, 2, 1, 1, 2, 0]], dtype=float)
    assert tour_cost(D, [0, 2, 5, 3, 1, 4]) == tour_cost(D, [0, 1, 4, 3, 5, 2])
    assert repetitive_nearest_neighbour(D) == [0, 1, 4, 3, 5, 2]


def test_pose_graph_rejects_non_finite_times():
    g = from_ascii("...")
    for move, rotate in ((1.0, math.nan), (math.inf, 1.0), (0.0, 1.0)):
        with pytest.raises(GasbenchError, match="finite move time > 0 s and rotate time >= 0 s"):
            build_pose_graph(g, 4, move, rotate)


def test_plan_tour_rejects_unreachable_and_bad_method():
    D = random_D(4, 0)
    D[1, 2] = np.inf
    with pytest.raises(GasbenchError, match="cannot be reached"):
        plan_tour(D)
    with pytest.raises(GasbenchError, match="unknown tour method"):
        plan_tour(random_D(3, 0), "christofides")


def test_conv_spp_claims_optimality_in_whole_configurations():
    # a 1-row map is covered by one configuration; the LP bound is exactly one too
    g = from_ascii(".....")
    c = build_candidates(g, SensorGeometry(4, 5, math.radians(90)))
    for t in (1.0, 30.0):
        cs = conv_spp(c.V, np.full(c.n, t))
        assert cs.n_selected == 1 and cs.status == CoverStatus.OPTIMAL
    # the rounding rule proper: the bound (7.19 configurations) is not attained, 8 are optimal
    c, _ = problem(8, 4, 90, seed=1)
    cs = conv_spp(c.V, np.full(c.n, 30.0))
    assert cs.status == CoverStatus.OPTIMAL and cs.lower_bound < cs.objective == 240.0
    c, _ = problem(12, 6, 90, seed=3)
    cs = conv_spp(c.V, np.full(c.n, 30.0))
    ex = exact_cover(c.V, np.full(c.n, 30.0))
    assert (cs.status == CoverStatus.OPTIMAL) == (cs.objective == ex.objective == 30.0 * math.ceil(
        cs.lower_bound / 30.0 - 1e-6))


def test_pose_graph_steps_and_their_times():
    """The one rule plan files, execution and the pose graph share: forward moves only
    along the 45° lattice (none at 30° with 12 headings), t_r per turn, √2 t_c diagonally."""
    assert [forward_step(h, 8) for h in range(8)] == [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1),
                                                      (-1, 0), (-1, 1)]
    assert forward_step(1, 12) is None and forward_step(3, 12) == (1, 0)
    assert step_time((2, 2, 0), (2, 2, 1), move_time=1.0, rotate_time=3.0) == 3.0
    assert step_time((2, 2, 1), (3, 3, 1), move_time=2.0, rotate_time=3.0) == pytest.approx(2 * math.sqrt(2))
    g = build_pose_graph(from_ascii("..\n.."), 8, 2.0, 3.0)
    # a yaw [rad] is the nearest heading, counter-clockwise from east like the headings
    step = 2 * math.pi / 8
    assert [heading_index(h * step, 8) for h in range(8)] == list(range(8))
    assert heading_index(0.6 * step, 8) == 1 and heading_index(0.4 * step, 8) == 0
    assert heading_index(-step, 8) == 7 and heading_index(2 * math.pi - 0.1 * step, 8) == 0
    assert heading_index(math.pi / 2, 4) == 1 and heading_index(-math.pi / 2, 4) == 3
    for a, b in ((g.node(0, 1), g.node(3, 1)), (g.node(0, 0), g.node(1, 0)), (g.node(0, 0), g.node(0, 1))):
        assert g.edge_cost(a, b) == pytest.approx(step_time(g.pose(a), g.pose(b), 2.0, 3.0))


@pytest.mark.parametrize("patience", [1, 2, 3])
def test_conv_spp_stops_after_patience_iterations_without_a_smaller_support(patience):
    """The stopping rule of Algorithm 1: a support no smaller than the best so far is a
    stale iteration; the loop ends at the ``patience``-th stale one in a row.  This map's
    supports run 45, 26, 23, 23, 22, 22, ...: equal supports count as stale."""
    c, cost = problem(12, 6, 90, seed=3)
    supports = [t["support"] for t in conv_spp(c.V, cost, ConvSPPOptions(patience=patience)).trace]
    best, stale = math.inf, 0
    for i, s in enumerate(supports):
        best, stale = (s, 0) if s < best else (best, stale + 1)
        if stale >= patience:
            assert i == len(supports) - 1, supports
            break
    else:
        raise AssertionError(f"the loop ran on without {patience} stale iterations: {supports}")
    capped = conv_spp(c.V, cost, ConvSPPOptions(patience=50, max_iterations=2))
    assert len(capped.trace) == 2 and c.covers_all(capped.selected)


def test_conv_spp_stops_once_the_support_is_at_most_the_target():
    c, cost = problem(12, 6, 90, seed=3)
    first = conv_spp(c.V, cost).trace[0]["support"]
    assert len(conv_spp(c.V, cost, ConvSPPOptions(support_target=first)).trace) == 1
    assert len(conv_spp(c.V, cost, ConvSPPOptions(support_target=first - 1)).trace) > 1


def test_conv_spp_fixes_the_columns_at_or_above_the_fix_threshold():
    """On this map the last LP has one column at exactly 1 and seven more in [0.5, 0.99):
    ``fix_threshold`` is inclusive (1.0 fixes the ones) and is the threshold used."""
    c, cost = problem(12, 6, 90, seed=3)
    fixed = {t: conv_spp(c.V, cost, ConvSPPOptions(fix_threshold=t)).info["fixed_by_lp"] for t in (1.0, 0.99, 0.5)}
    assert fixed[1.0] == fixed[0.99] == 1 and fixed[0.5] == 8
    assert conv_spp(c.V, cost, ConvSPPOptions(fix_threshold=None)).info["fixed_by_lp"] == 0


def test_conv_spp_bound_counts_the_columns_the_reductions_fix():
    """With reductions before the LPs, the lower bound is the fixed columns' cost plus the
    reduced LP: it equals the first LP objective in the trace, lies between the full LP
    optimum and the ILP optimum."""
    from gasbench.planners.lp import FullHighsLP

    c, cost = problem(12, 6, 90, seed=3)
    cs = conv_spp(c.V, cost, ConvSPPOptions(reduce_rounds=3))
    assert cs.info["fixed_by_reduction"] >= 1
    A = sp.csc_matrix(c.V)
    full_lp = float(cost @ FullHighsLP(A, cost).solve(cost))
    assert cs.lower_bound == pytest.approx(cs.trace[0]["lp_objective"])
    assert full_lp - 1e-9 <= cs.lower_bound <= exact_cover(c.V, cost).objective + 1e-9


def test_greedy_lower_bound_is_its_objective_over_the_harmonic_number():
    # the largest set sees 3 cells: H(3) = 1 + 1/2 + 1/3
    V = sp.csr_matrix(np.array([[1, 0, 0], [1, 1, 0], [1, 0, 1], [0, 1, 1]], dtype=bool))
    gr = greedy_cover(V, np.ones(3))
    assert gr.objective == 2.0 and gr.lower_bound == pytest.approx(2.0 / (1 + 1 / 2 + 1 / 3))
