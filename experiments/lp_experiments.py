"""Scratch measurements for the conv-SPP LP back ends (not part of the library).

Usage: ``python experiments/lp_experiments.py COMMAND INSTANCE...`` with COMMAND one of
build, check, bench CLASS, solvers, batches, seeds, near-seeds, phases, rounds, node-ab,
primal-ab, cg-primal-ab; INSTANCE is indoor, outdoor or SIZE_RADIUS[_SEED] (a random map, φ = 180°),
e.g. 70_30_0.
``node-limits SIZE...`` takes map sizes instead and runs fig7's maps of those sizes.
"""

from __future__ import annotations

import functools
import math
import pickle
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

CACHE = Path(tempfile.gettempdir()) / "gasbench-lp-instances"  # scratch cache, not results


def instance(name: str) -> tuple[sp.csc_matrix, np.ndarray, sp.csc_matrix, np.ndarray]:
    """(A raw, cost raw, A reduced, cost reduced) for a named instance, cached on disk."""
    f = CACHE / f"{name}.pkl"
    if f.exists():
        return pickle.loads(f.read_bytes())
    from gasbench.candidates import SensorGeometry, build_candidates
    from gasbench.grid import random_map
    from gasbench.planners.reduce import reduce_cover

    if name in ("indoor", "outdoor"):
        from gasbench.pipeline import load_problem
        from gasbench.scenario import load_scenario

        c = load_problem(load_scenario(name)).cands
    else:
        size, r = (int(v) for v in name.split("_")[0:2])
        seed = int(name.split("_")[2]) if name.count("_") >= 2 else 1
        g = random_map(size, 0.1, seed=seed)
        c = build_candidates(g, SensorGeometry(4, r, math.radians(180)))
    A = sp.csc_matrix(c.V)
    cost = np.ones(A.shape[1])
    red = reduce_cover(sp.csr_matrix(A), cost)
    out = (A, cost, sp.csc_matrix(red.A), red.cost)
    CACHE.mkdir(exist_ok=True)
    f.write_bytes(pickle.dumps(out))
    return out


def build(name: str) -> None:
    """Build (and cache) an instance; print its raw and reduced sizes."""
    t = time.perf_counter()
    A, _, Ar, _ = instance(name)
    print(name, A.shape, A.nnz, "reduced", Ar.shape, Ar.nnz, f"{time.perf_counter() - t:.1f}s")


def reweight_check(name: str, n_iter: int = 6) -> None:
    """Objectives of RowColumnGenerationLP vs FullHighsLP along a re-weighting trajectory."""
    from gasbench.planners.cover import epsilon
    from gasbench.planners.lp import ColumnGenerationLP, FullHighsLP, RowColumnGenerationLP

    _, _, Ar, cr = instance(name)
    lps = {"full": FullHighsLP(Ar, cr), "cg": ColumnGenerationLP(Ar, cr), "rcg": RowColumnGenerationLP(Ar, cr)}
    W = np.ones(Ar.shape[1])
    for k in range(1, n_iter + 1):
        c = W * cr
        xs = {key: lp.solve(c) for key, lp in lps.items()}
        objs = {key: float(c @ x) for key, x in xs.items()}
        feas = {key: float((Ar @ x).min()) for key, x in xs.items()}
        err = max(abs(v - objs["full"]) for v in objs.values())
        print(name, k, {k2: round(v, 8) for k2, v in objs.items()}, "max|diff|", f"{err:.1e}",
              "min Ax", {k2: round(v, 8) for k2, v in feas.items()}, flush=True)
        W = epsilon(k) / (xs["rcg"] + epsilon(k))


def bench(name: str, cls_name: str) -> None:
    """First-LP and whole conv-SPP seconds (wall and CPU) with the given LP class for 'highs'."""
    import gasbench.planners.cover as cover
    import gasbench.planners.lp as lpmod

    A, cost, _, _ = instance(name)
    cls = getattr(lpmod, cls_name)
    first: dict[str, float] = {}

    class Timed(cls):  # type: ignore[misc, valid-type]
        def solve(self, c):
            t, p = time.perf_counter(), time.process_time()
            x = super().solve(c)
            if "wall" not in first:
                first["wall"], first["cpu"] = time.perf_counter() - t, time.process_time() - p
            return x

    orig = cover.RowColumnGenerationLP  # what the 'highs' back end builds (cover._make_lp)
    cover.RowColumnGenerationLP = Timed
    try:
        t, p = time.perf_counter(), time.process_time()
        res = cover.conv_spp(A, cost, cover.ConvSPPOptions(backend=cover.LPBackend.HIGHS))
        wall, cpu = time.perf_counter() - t, time.process_time() - p
    finally:
        cover.RowColumnGenerationLP = orig
    print(f"{name} {cls_name}: first LP {first['wall']:.2f}s wall / {first['cpu']:.2f}s cpu; conv-SPP "
          f"{wall:.2f}s wall / {cpu:.2f}s cpu; lb {res.lower_bound:.6f} obj {res.objective:.1f} "
          f"iters {res.info['iterations']} status {res.status} timings {res.timings}", flush=True)

def solvers(name: str) -> None:
    """The first (unweighted) LP on the raw instance: row/column generation against HiGHS
    dual simplex, IPM (with crossover) and PDLP on the whole LP [s]."""
    from gasbench.planners.lp import RowColumnGenerationLP, highs, pass_cover_model, run_lp

    A, cost, _, _ = instance(name)
    t = time.perf_counter()
    x = RowColumnGenerationLP(A, cost).solve(cost)
    print(f"{name} row/column generation: {time.perf_counter() - t:.2f}s, z = {cost @ x:.6f}", flush=True)
    for solver in ("simplex", "ipm", "pdlp"):
        h = highs()
        pass_cover_model(h, A, cost, integer=False)
        h.setOptionValue("solver", solver)
        t = time.perf_counter()
        run_lp(h)
        print(f"{name} whole LP, {solver}: {time.perf_counter() - t:.2f}s, "
              f"z = {h.getInfo().objective_function_value:.6f}", flush=True)


def batches(name: str) -> None:
    """The first LP by row/column generation for several working-set policies [s]:
    initial rows, rows and columns added per round, and the row-similarity threshold."""
    from gasbench.planners.lp import RowColumnGenerationLP

    A, cost, _, _ = instance(name)
    policies = [(200, 200, 200, 0.3), (200, 400, 400, 0.3), (200, 800, 800, 0.3), (200, 100, 100, 0.3),
                (400, 400, 400, 0.3), (200, 200, 200, 0.5), (200, 200, 200, 0.7), (200, 200, 200, 0.9),
                (200, 200, 200, 1.01)]
    for first, rows, cols, overlap in policies:
        t = time.perf_counter()
        lp = RowColumnGenerationLP(A, cost, first_rows=first, row_batch=rows, col_batch=cols, overlap=overlap)
        x = lp.solve(cost)
        print(f"{name} first_rows {first} row_batch {rows} col_batch {cols} overlap {overlap}: "
              f"{time.perf_counter() - t:.2f}s, {lp.rounds} rounds, master {len(lp.rows)} x {len(lp.cols)}, "
              f"z = {cost @ x:.6f}", flush=True)


def _seeded(name: str, A: sp.csc_matrix, cost: np.ndarray, label: str, rows: np.ndarray | None,
            cols: np.ndarray | None) -> None:
    """Time the first LP from a master seeded with ``rows`` and ``cols`` [s] and print it."""
    from gasbench.planners.lp import RowColumnGenerationLP

    t = time.perf_counter()
    seeded = RowColumnGenerationLP(A, cost, rows=rows, cols=cols)
    xs = seeded.solve(cost)
    print(f"{name} seeded with {label} ({0 if rows is None else rows.size} rows, "
          f"{0 if cols is None else cols.size} columns): {time.perf_counter() - t:.2f}s, "
          f"{seeded.rounds} rounds, z = {cost @ xs:.6f}", flush=True)


def seeds(name: str) -> None:
    """How much of the first LP's time is finding the working set [s].

    Solves the first LP by row/column generation from the greedy start, then again from
    seeds taken from that optimum (its tight rows and positive columns, each alone and
    together), and times HiGHS re-solving the final master after one satisfied row is
    added: the fixed cost of a model change, paid once per generation round.
    """
    from gasbench.planners.lp import RowColumnGenerationLP

    A, cost, _, _ = instance(name)
    t = time.perf_counter()
    lp = RowColumnGenerationLP(A, cost)
    x = lp.solve(cost)
    print(f"{name} greedy start: {time.perf_counter() - t:.2f}s, {lp.rounds} rounds, master "
          f"{len(lp.rows)} x {len(lp.cols)}, z = {cost @ x:.6f}", flush=True)
    tight = np.flatnonzero(np.abs(A @ x - 1.0) < 1e-9)
    positive = np.flatnonzero(x > 1e-9)
    for label, rows, cols in (("tight rows + positive columns", tight, positive), ("tight rows", tight, None),
                              ("positive columns", None, positive)):
        _seeded(name, A, cost, label, rows, cols)
    spare = np.flatnonzero(lp.row_pos < 0)[:1]
    lp._add_rows(spare)
    t = time.perf_counter()
    lp.h.run()
    print(f"{name} re-solve after adding 1 satisfied row: {time.perf_counter() - t:.3f}s, "
          f"{lp.h.getInfo().simplex_iteration_count} simplex iterations", flush=True)


def near_seeds(name: str) -> None:
    """How good a predicted working set must be [s]: the first LP seeded with its own
    optimum's working set, then with near misses of it: supersets (rows covered at most
    1.2-2 times, columns of reduced cost at most 0.05-0.2) and subsets (5 % or 20 % of the
    tight rows or positive columns dropped at random, seed 0).  An approximate LP solver
    could only predict such near misses."""
    from gasbench.planners.lp import RowColumnGenerationLP

    A, cost, _, _ = instance(name)
    lp = RowColumnGenerationLP(A, cost)
    x = lp.solve(cost)
    y = np.zeros(A.shape[0])
    y[np.asarray(lp.rows)] = np.asarray(lp.h.getSolution().row_dual)
    reduced = cost - A.T @ y
    cover = A @ x
    tight, positive = np.flatnonzero(cover <= 1 + 1e-9), np.flatnonzero(x > 1e-9)
    rng = np.random.default_rng(0)
    cases = [("own optimum", tight, positive)]
    cases += [(f"rows covered <= {d}", np.flatnonzero(cover <= d), positive) for d in (1.2, 1.5, 2.0)]
    cases += [(f"columns reduced cost <= {e}", tight, np.flatnonzero(reduced <= e)) for e in (0.05, 0.1, 0.2)]
    for f in (0.05, 0.2):
        cases.append((f"{f:.0%} of the rows dropped", tight[rng.random(tight.size) > f], positive))
        cases.append((f"{f:.0%} of the columns dropped", tight, positive[rng.random(positive.size) > f]))
    for label, rows, cols in cases:
        _seeded(name, A, cost, label, rows, cols)


def phases(name: str) -> None:
    """conv-SPP's seconds per phase on an instance [s]: first LP, second LP, the re-weighted
    LPs (k >= 2), the support ILP, and the total; with iterations, selection and bound."""
    from gasbench.planners.cover import conv_spp

    A, cost, _, _ = instance(name)
    c = conv_spp(A, cost)
    t = c.trace
    print(f"{name}: {len(t)} iterations, {c.n_selected} selected, LB {c.lower_bound:.3f}; first LP "
          f"{t[0]['seconds']:.2f}s, second {t[1]['seconds'] if len(t) > 1 else 0.0:.2f}s, k>=2 "
          f"{sum(r['seconds'] for r in t[1:]):.2f}s, ILP {c.timings['ilp']:.2f}s, total {c.timings['total']:.2f}s",
          flush=True)


def rounds(name: str) -> None:
    """The first LP round by round [s], on the unreduced instance as ``batches`` and
    ``seeds`` use it: each master solve's seconds, simplex iterations and master size, and
    their totals.  A round's time is its iterations plus the fixed cost of the model change
    before it (HiGHS refactorises the basis; ``seeds`` times one)."""
    import gasbench.planners.lp as lpmod

    A, cost, _, _ = instance(name)
    log: list[tuple[float, int, int, int]] = []
    run = lpmod.run_lp

    def timed(h) -> None:
        t = time.perf_counter()
        run(h)
        log.append((time.perf_counter() - t, h.getInfo().simplex_iteration_count, h.getNumRow(), h.getNumCol()))

    lpmod.run_lp = timed
    try:
        t = time.perf_counter()
        lpmod.RowColumnGenerationLP(A, cost).solve(cost)
        total = time.perf_counter() - t
    finally:
        lpmod.run_lp = run
    for k, (sec, its, m, n) in enumerate(log, start=1):
        print(f"{name} round {k}: {sec:.3f}s, {its} iterations, master {m} x {n}")
    print(f"{name}: {len(log)} rounds, {sum(r[1] for r in log)} iterations, HiGHS {sum(r[0] for r in log):.2f}s "
          f"of {total:.2f}s", flush=True)


def node_limits(size: str, limits: tuple[int, ...] = (1, 10, 100, 1000)) -> None:
    """conv-SPP's support ILP at node limits against its proven optimum, on the maps of
    experiments/fig7.yaml of one size (r in {15, 30}, φ in {180°, 90°}, seeds 0-9): per
    map the nodes and seconds of the proof, and which limits end above the optimum."""
    import gasbench.planners.cover as cover
    from gasbench.candidates import SensorGeometry, build_candidates
    from gasbench.grid import random_map

    real = cover._support_ilp
    seen: list[tuple] = []

    def spy(A, cost, fix, time_limit, node_limit=None):
        seen.append((A, cost, fix, time_limit))
        return real(A, cost, fix, time_limit, node_limit)

    n = int(size)
    worse = dict.fromkeys(limits, 0)
    cover._support_ilp = spy
    try:
        for r in (15, 30):
            for fov in (180, 90):
                for seed in range(10):
                    seen.clear()
                    V = build_candidates(random_map(n, 0.1, seed=seed), SensorGeometry(4, r, math.radians(fov))).V
                    cover.conv_spp(V, np.ones(V.shape[1]), cover.ConvSPPOptions(ilp_node_limit=None))
                    A, cost, fix, tl = seen[0]
                    t = time.perf_counter()
                    _, status, proof = real(A, cost, fix, tl, None)
                    seconds = time.perf_counter() - t
                    above = [lim for lim in limits if real(A, cost, fix, tl, lim)[2]["objective"]
                             > proof["objective"] + 1e-6]
                    for lim in above:
                        worse[lim] += 1
                    print(f"{n}x{n} r={r} fov={fov} seed={seed}: support ILP {proof.get('rows', 0)} x "
                          f"{proof.get('cols', 0)}, {status}, {proof.get('nodes', 0)} nodes, {seconds:.2f}s; "
                          f"limits above the optimum: {above}", flush=True)
    finally:
        cover._support_ilp = real
    print(f"{n}x{n}: maps whose support ILP ends above its optimum, per node limit: {worse}", flush=True)


def node_ab(name: str) -> None:
    """conv-SPP with the support ILP proven (``ilp_node_limit=None``) against the default
    node limit, in one process, alternating which runs first [s]."""
    from gasbench.planners.cover import ConvSPPOptions, conv_spp

    A, cost, _, _ = instance(name)
    order = (None, 1000) if sum(map(ord, name)) % 2 == 0 else (1000, None)
    for limit in order:
        c = conv_spp(A, cost, ConvSPPOptions(ilp_node_limit=limit))
        print(f"{name} node limit {limit}: {c.n_selected} selected, support ILP {c.info['support_ilp']['nodes']} "
              f"nodes ({c.info['support_ilp_status']}), ILP {c.timings['ilp']:.2f}s, total {c.timings['total']:.2f}s",
              flush=True)


def primal_ab(name: str, backend: str = "highs") -> None:
    """conv-SPP with the re-weighted LPs re-solved by primal simplex from the last basis
    (the default) against HiGHS's dual simplex there, in one process, the order
    alternating between instances: seconds per phase [s], the simplex iterations of all
    LPs, and whether the selections agree (the LPs are degenerate, so the two may end at
    different optima).  ``backend`` ``highs-cg`` compares the column-generation LP's
    primal solves instead."""
    import functools

    import gasbench.planners.cover as cover
    import gasbench.planners.lp as lpmod

    attr = {"highs": "RowColumnGenerationLP", "highs-cg": "ColumnGenerationLP"}[backend]
    cls = getattr(lpmod, attr)
    options = cover.ConvSPPOptions(backend=cover.LPBackend(backend))
    A, cost, _, _ = instance(name)
    iterations = [0]
    run = lpmod.run_lp

    def counted(h) -> None:
        run(h)
        iterations[0] += h.getInfo().simplex_iteration_count

    order = (True, False) if sum(map(ord, name)) % 2 == 0 else (False, True)
    selections = {}
    lpmod.run_lp = counted
    try:
        for primal in order:
            setattr(cover, attr, functools.partial(cls, primal_restart=primal))
            iterations[0] = 0
            c = cover.conv_spp(A, cost, options)
            selections[primal] = c.selected
            print(f"{name} {backend} primal restart {primal}: {c.n_selected} selected, first LP "
                  f"{c.trace[0]['seconds']:.2f}s, re-weighted LPs {sum(r['seconds'] for r in c.trace[1:]):.2f}s, "
                  f"{iterations[0]} simplex iterations, total {c.timings['total']:.2f}s", flush=True)
    finally:
        setattr(cover, attr, cls)
        lpmod.run_lp = run
    print(f"{name} {backend}: same selection {np.array_equal(selections[True], selections[False])}", flush=True)


COMMANDS = {"build": build, "check": reweight_check, "solvers": solvers, "batches": batches, "seeds": seeds,
            "near-seeds": near_seeds, "phases": phases, "rounds": rounds,
            "node-limits": node_limits, "node-ab": node_ab, "primal-ab": primal_ab,
            "cg-primal-ab": functools.partial(primal_ab, backend="highs-cg")}

if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1] == "bench":
        for name in sys.argv[3:]:
            bench(name, sys.argv[2])
    elif len(sys.argv) > 1 and sys.argv[1] in COMMANDS:
        for name in sys.argv[2:]:
            COMMANDS[sys.argv[1]](name)
    else:
        sys.exit(__doc__)
