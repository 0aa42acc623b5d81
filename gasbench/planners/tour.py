"""Tours over the selected configurations (paper §V): an asymmetric TSP.

Input is the travel-time matrix ``D`` [s] between tour nodes, node 0 being the robot's
start pose; ``D[i, j]`` is the pose-graph shortest path from node *i* to node *j*
(asymmetric: turning costs depend on the direction of travel).  A tour starts at 0,
visits every node once and returns to 0.

* ``rnn`` — repetitive nearest neighbour (paper ref. [22]): nearest-neighbour tours
  from every node, the cheapest kept, rotated to start at 0;
* ``improved`` — ``rnn`` then local search with moves valid for asymmetric costs:
  Or-opt (move a segment of 1-3 nodes elsewhere, same direction) and 2-opt (reverse a
  segment, its reversed cost computed exactly), to a local optimum;
* ``exact`` — Held-Karp dynamic programming up to 13 configurations, else an ILP
  (assignment + subtour-elimination cuts added as violated) with HiGHS.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections.abc import Sequence

import numpy as np

from gasbench.errors import GasbenchError

__all__ = [
    "TOUR_METHODS",
    "Tour",
    "TourMethod",
    "exact_tour",
    "improve_tour",
    "plan_tour",
    "repetitive_nearest_neighbour",
    "tour_cost",
]


class TourMethod(enum.StrEnum):
    RNN = "rnn"
    IMPROVED = "improved"
    EXACT = "exact"


@dataclasses.dataclass(frozen=True)
class Tour:
    """A closed tour over nodes 0..k.

    Attributes:
        order: node sequence starting with 0 (the start pose), each node once; the
            return to 0 is implied.
        cost: travel time of the closed tour [s].
        method: how it was found.
        optimal: proven optimal.
        lower_bound: a lower bound on the optimal tour [s] (equal to cost if optimal).
        seconds: wall time [s].
    """

    order: tuple[int, ...]
    cost: float
    method: str
    optimal: bool = False
    lower_bound: float = 0.0
    seconds: float = 0.0


def tour_cost(D: np.ndarray, order: list[int] | tuple[int, ...]) -> float:
    """Closed-tour travel time [s]."""
    o = np.asarray(order, dtype=int)
    return float(D[o, np.roll(o, -1)].sum()) if o.size > 1 else 0.0


def _rotate_to_start(order: list[int]) -> list[int]:
    i = order.index(0)
    return order[i:] + order[:i]


def repetitive_nearest_neighbour(D: np.ndarray) -> list[int]:
    """Nearest-neighbour tours from every node; the cheapest, rotated to start at 0."""
    n = D.shape[0]
    best, best_cost = None, math.inf
    for s in range(n):
        visited = np.zeros(n, dtype=bool)
        visited[s] = True
        order = [s]
        cur = s
        for _ in range(n - 1):
            row = np.where(visited, np.inf, D[cur])
            nxt = int(np.argmin(row))
            order.append(nxt)
            visited[nxt] = True
            cur = nxt
        c = tour_cost(D, order)
        if c < best_cost - 1e-9:
            best, best_cost = order, c
    return _rotate_to_start(best)


def improve_tour(D: np.ndarray, order: list[int], max_passes: int | None = None) -> list[int]:
    """Or-opt and asymmetric 2-opt to a local optimum (first improvement).

    Every pass makes one strictly improving move, so the search ends; ``max_passes``
    caps the passes (None: until no move improves, the local optimum).
    """
    t = list(order)
    n = len(t)
    if n <= 2:  # one tour only; with 3 nodes its two directions may differ in cost
        return t
    eps = 1e-9
    passes = 0
    while max_passes is None or passes < max_passes:
        passes += 1
        improved = False
        # Or-opt: move segment t[i:i+L] between t[j] and t[j+1] (positions in the cycle)
        for L in (1, 2, 3):
            for i in range(1, n - L + 1):  # never move node 0 (position 0)
                seg = t[i : i + L]
                prev, nxt = t[i - 1], t[(i + L) % n]
                remove_gain = D[prev, seg[0]] + D[seg[-1], nxt] - D[prev, nxt]
                rest = t[:i] + t[i + L :]
                for j in range(len(rest)):
                    a, b = rest[j], rest[(j + 1) % len(rest)]
                    if a == prev:
                        continue
                    add = D[a, seg[0]] + D[seg[-1], b] - D[a, b]
                    if add < remove_gain - eps:
                        t = rest[: j + 1] + seg + rest[j + 1 :]
                        improved = True
                        break
                if improved:
                    break
            if improved:
                break
        if improved:
            continue
        # 2-opt: reverse t[i..j]; asymmetric, so the reversed inner cost is recomputed
        tt = np.asarray([*t, t[0]])
        fwd = D[tt[:-1], tt[1:]]                    # fwd[m] = D[t_m, t_{m+1}]
        bwd = D[tt[1:], tt[:-1]]                    # bwd[m] = D[t_{m+1}, t_m]
        cf = np.concatenate([[0.0], np.cumsum(fwd)])
        cb = np.concatenate([[0.0], np.cumsum(bwd)])
        for i in range(1, n - 1):
            for j in range(i + 1, n):
                a, b = tt[i - 1], tt[j + 1]
                old = fwd[i - 1] + (cf[j] - cf[i]) + fwd[j]
                new = D[a, tt[j]] + (cb[j] - cb[i]) + D[tt[i], b]
                if new < old - eps:
                    t = t[:i] + t[i : j + 1][::-1] + t[j + 1 :]
                    improved = True
                    break
            if improved:
                break
        if not improved:
            break
    return t


def _held_karp(D: np.ndarray) -> tuple[list[int], float]:
    """Exact DP over subsets of nodes 1..k (k <= ~13)."""
    n = D.shape[0]
    k = n - 1
    if k == 0:
        return [0], 0.0
    full = 1 << k
    dp = np.full((full, k), np.inf)
    parent = np.full((full, k), -1, dtype=np.int64)
    for j in range(k):
        dp[1 << j, j] = D[0, j + 1]
    inner = D[1:, 1:]
    bits = 1 << np.arange(k)
    for mask in range(1, full):
        row = dp[mask]  # inf for nodes not in mask
        if not np.isfinite(row).any():
            continue
        cand = row[:, None] + inner          # (from i, to j)
        i_best = np.argmin(cand, axis=0)
        val = cand[i_best, np.arange(k)]
        out = (mask & bits) == 0
        for j in np.flatnonzero(out):
            nm = mask | int(bits[j])
            if val[j] < dp[nm, j]:
                dp[nm, j] = val[j]
                parent[nm, j] = i_best[j]
    last = dp[full - 1] + D[1:, 0]
    j = int(np.argmin(last))
    cost = float(last[j])
    order = []
    mask = full - 1
    while j >= 0:
        order.append(j + 1)
        pj = int(parent[mask, j])
        mask ^= 1 << j
        j = pj
    return [0, *order[::-1]], cost


def _ilp_tour(D: np.ndarray, time_limit: float, start: list[int]) -> tuple[list[int], float, bool, float]:
    """Assignment ILP with subtour-elimination cuts added as violated (DFJ)."""
    import highspy

    n = D.shape[0]
    arcs = [(i, j) for i in range(n) for j in range(n) if i != j]
    idx = {a: k for k, a in enumerate(arcs)}
    from gasbench.planners.lp import highs

    h = highs()
    # HiGHS stops at a relative gap of 1e-4 by default and calls that optimal; tour times
    # of ~1e4 s would then be "optimal" up to a second.  Prove them (to 1e-6 s).
    h.setOptionValue("mip_rel_gap", 0.0)
    h.setOptionValue("mip_abs_gap", 1e-6)
    m = len(arcs)
    inf = highspy.kHighsInf
    h.addCols(m, np.array([D[i, j] for i, j in arcs], float), np.zeros(m), np.ones(m), 0,
              np.zeros(m, np.int32), np.zeros(0, np.int32), np.zeros(0))
    h.changeColsIntegrality(m, np.arange(m, dtype=np.int32), np.array([highspy.HighsVarType.kInteger] * m))
    for v in range(n):
        out = [idx[(v, j)] for j in range(n) if j != v]
        inn = [idx[(i, v)] for i in range(n) if i != v]
        h.addRow(1.0, 1.0, len(out), np.array(out, np.int32), np.ones(len(out)))
        h.addRow(1.0, 1.0, len(inn), np.array(inn, np.int32), np.ones(len(inn)))
    t0 = time.perf_counter()
    best, best_cost = list(start), tour_cost(D, start)
    bound = 0.0
    while True:
        remaining = time_limit - (time.perf_counter() - t0)
        if remaining <= 0:
            return best, best_cost, False, bound
        h.setOptionValue("time_limit", remaining)
        sol = highspy.HighsSolution()
        x0 = np.zeros(m)
        for a, b in zip(best, best[1:] + best[:1], strict=True):
            x0[idx[(a, b)]] = 1.0
        sol.col_value = x0
        sol.value_valid = True
        h.setSolution(sol)
        h.run()
        status = h.modelStatusToString(h.getModelStatus())
        info = h.getInfo()
        bound = max(bound, float(info.mip_dual_bound)) if np.isfinite(info.mip_dual_bound) else bound
        x = np.asarray(h.getSolution().col_value)
        if x.size != m:
            return best, best_cost, False, bound
        succ = {i: j for (i, j), v in zip(arcs, x, strict=True) if v > 0.5}
        # split into cycles
        seen, cycles = set(), []
        for s in range(n):
            if s in seen:
                continue
            cyc, v = [], s
            while v not in seen:
                seen.add(v)
                cyc.append(v)
                v = succ[v]
            cycles.append(cyc)
        if len(cycles) == 1:
            order = _rotate_to_start(cycles[0])
            cost = tour_cost(D, order)
            optimal = status == "Optimal"
            if cost < best_cost:
                best, best_cost = order, cost
            return best, best_cost, optimal, (best_cost if optimal else bound)
        if status != "Optimal":
            return best, best_cost, False, bound
        for cyc in cycles:
            members = [idx[(i, j)] for i in cyc for j in cyc if i != j]
            h.addRow(-inf, len(cyc) - 1.0, len(members), np.array(members, np.int32), np.ones(len(members)))


#: Configurations up to which the exact tour is Held-Karp's dynamic programme; beyond, the ILP.
HELD_KARP_MAX = 13


def exact_tour(D: np.ndarray, time_limit: float = 60.0, start: list[int] | None = None) -> Tour:
    """Optimal tour: Held-Karp for <= 13 configurations, else ILP with subtour cuts."""
    t0 = time.perf_counter()
    n = D.shape[0]
    if n - 1 <= HELD_KARP_MAX:
        order, cost = _held_karp(D)
        return Tour(tuple(order), cost, TourMethod.EXACT, True, cost, time.perf_counter() - t0)
    start = start or improve_tour(D, repetitive_nearest_neighbour(D))
    order, cost, optimal, bound = _ilp_tour(D, time_limit, start)
    return Tour(tuple(order), cost, TourMethod.EXACT, optimal, bound, time.perf_counter() - t0)


def plan_tour(D: np.ndarray, method: str | TourMethod = TourMethod.IMPROVED, time_limit: float = 60.0,
              order: Sequence[int] | None = None) -> Tour:
    """A closed tour from node 0 over all nodes of the travel-time matrix ``D`` [s].

    ``order``, if given, is a tour the caller already has (e.g. an online planner's own
    visiting order, node 0 first): ``improved`` then also improves it and keeps the
    cheaper of the two local optima (rnn's on a tie), and ``exact`` starts its ILP from
    that one, so neither ends above the caller's tour.  ``rnn`` ignores it.
    """
    D = np.asarray(D, dtype=float)
    if D.ndim != 2 or D.shape[0] != D.shape[1] or D.shape[0] < 1:
        raise GasbenchError(f"travel-time matrix must be square and non-empty, got shape {D.shape}")
    if not np.isfinite(D).all():
        bad = np.argwhere(~np.isfinite(D))[0]
        raise GasbenchError(f"tour node {bad[1]} cannot be reached from tour node {bad[0]}")
    try:
        key = TourMethod(method)
    except ValueError:
        from gasbench.errors import did_you_mean

        names = [m.value for m in TourMethod]
        raise GasbenchError(f"unknown tour method '{method}'{did_you_mean(str(method), names)}; "
                            f"allowed: {', '.join(names)}") from None
    given = None
    if order is not None:
        given = [int(v) for v in order]
        if sorted(given) != list(range(D.shape[0])) or given[0] != 0:
            raise GasbenchError(f"a given tour must visit the nodes 0..{D.shape[0] - 1} once each, starting at 0; "
                                f"got {given}")
    t0 = time.perf_counter()

    def best_improved() -> list[int]:
        best = improve_tour(D, repetitive_nearest_neighbour(D))
        if given is not None:
            other = improve_tour(D, given)
            if tour_cost(D, other) < tour_cost(D, best) - 1e-9:
                best = other
        return best

    if key == TourMethod.EXACT:  # Held-Karp (up to 13 configurations) needs no start
        warm = given is not None and D.shape[0] - 1 > HELD_KARP_MAX
        return exact_tour(D, time_limit, start=best_improved() if warm else None)
    tour = repetitive_nearest_neighbour(D) if key == TourMethod.RNN else best_improved()
    cost = tour_cost(D, tour)
    optimal = D.shape[0] <= 2  # with one configuration there is only one tour
    return Tour(tuple(tour), cost, key, optimal, cost if optimal else 0.0, time.perf_counter() - t0)


TOUR_METHODS = tuple(m.value for m in TourMethod)
