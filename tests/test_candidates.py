"""The visibility matrix against a slow exact reference, and its geometric properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import segment_blocked, visibility_reference

from gasbench.candidates import SensorGeometry, build_candidates, check_coverable, crossings
from gasbench.errors import GasbenchError, InfeasibleError
from gasbench.grid import OccupancyGrid, from_ascii, random_map


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("fov_deg", [60, 90, 180, 270, 360])
def test_matches_exact_reference_on_random_maps(seed, fov_deg):
    g = random_map(9, 0.2, seed=seed, connected=False)
    unk = np.zeros(g.shape, dtype=bool)
    unk[seed, :3] = True
    g = g.with_layers(unknown=unk & ~g.occupied)
    geom = SensorGeometry(4, 4.5 + seed * 0.5, math.radians(fov_deg))
    c = build_candidates(g, geom)
    assert np.array_equal(c.V.toarray(), visibility_reference(g, geom))


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("min_range", [0.5, 1.0, 1.5, 2.2])
def test_blind_zone_matches_the_reference(seed, min_range):
    g = random_map(9, 0.2, seed=seed, connected=False)
    geom = SensorGeometry(4, 4.5, math.radians(120), min_range_cells=min_range)
    c = build_candidates(g, geom)
    assert np.array_equal(c.V.toarray(), visibility_reference(g, geom))
    plain = build_candidates(g, SensorGeometry(4, 4.5, math.radians(120)))
    # the blind zone only removes entries, and removes every own cell
    assert (c.V.toarray() <= plain.V.toarray()).all()
    assert not any(c.cell[k] in c.seen_by(k) for k in range(c.n))


def test_blind_zone_must_be_inside_the_radius():
    with pytest.raises(GasbenchError, match="minimum range"):
        SensorGeometry(4, 3.0, math.pi, min_range_cells=3.0)
    with pytest.raises(GasbenchError, match="minimum range"):
        SensorGeometry(4, 3.0, math.pi, min_range_cells=-1.0)


def test_unknown_cells_block_only_when_asked():
    g = from_ascii(".?..", cell_size=1.0)
    seen_blocked = build_candidates(g, SensorGeometry(1, 5, math.radians(10), unknown_blocks=True))
    seen_open = build_candidates(g, SensorGeometry(1, 5, math.radians(10), unknown_blocks=False))
    # free cells: (0,0), (0,2), (0,3); candidate 0 looks east from (0,0)
    assert seen_blocked.seen_by(0).tolist() == [0]
    assert sorted(seen_open.seen_by(0).tolist()) == [0, 1, 2]
    assert seen_open.n_free == 3  # unknown cells are never targets


def test_corner_rule_a_beam_grazing_an_obstacle_corner_is_blocked():
    # diagonal from (0,0) to (2,2) passes the corner shared by (0,1)/(1,0) ... top row first
    sealed = from_ascii("""
        ...
        .#.
        ...
    """)
    assert segment_blocked(sealed.occupied, (0, 0), (2, 2))
    diag = from_ascii("""
        ...
        #..
        .#.
    """)  # (0,1) and (1,0) occupied: they touch at the corner the diagonal passes
    assert segment_blocked(diag.occupied, (0, 0), (1, 1))
    one = from_ascii("""
        ...
        #..
        ...
    """)  # only one of the two: the beam grazes its corner, which blocks too
    assert segment_blocked(one.occupied, (0, 0), (1, 1))
    free = from_ascii("...\n...\n...")
    assert not segment_blocked(free.occupied, (0, 0), (2, 2))
    for grid, blocked in ((diag, True), (one, True), (free, False)):
        c = build_candidates(grid, SensorGeometry(8, 3, math.radians(1)))
        src = int(np.flatnonzero((c.cells == [0, 0]).all(1))[0])
        tgt = int(np.flatnonzero((c.cells == [1, 1]).all(1))[0])
        cand = src * 8 + 1  # heading 45°
        assert (tgt in c.seen_by(cand)) is not blocked


def test_own_cell_always_seen_and_candidate_layout():
    g = random_map(6, 0.1, seed=1)
    c = build_candidates(g, SensorGeometry(4, 2, math.radians(30)))
    assert c.n == 4 * g.n_free
    for cand in range(c.n):
        assert c.cell[cand] == cand // 4 and c.heading[cand] == cand % 4
        assert c.cell[cand] in c.seen_by(cand)
    assert np.allclose(c.angle(np.arange(4)), [0, math.pi / 2, math.pi, 3 * math.pi / 2])


def test_sector_boundary_is_inclusive():
    g = from_ascii(".....\n.....\n.....")
    # from the middle of the bottom row, heading north (h=1), φ = 90°: the 45° cells count
    c = build_candidates(g, SensorGeometry(4, 1.5, math.radians(90)))
    src = int(np.flatnonzero((c.cells == [0, 2]).all(1))[0])
    seen = {tuple(x) for x in c.cells[c.seen_by(src * 4 + 1)].tolist()}
    assert seen == {(0, 2), (1, 1), (1, 2), (1, 3)}


def test_crossings_of_a_straight_line():
    cr = crossings(3.0)
    k = int(np.flatnonzero((cr.offsets == [0, 3]).all(1))[0])
    assert cr.cell_off[cr.cell_ptr[k] : cr.cell_ptr[k + 1]].tolist() == [[0, 1], [0, 2]]


def test_bad_geometry_is_an_error():
    with pytest.raises(GasbenchError, match="radius"):
        SensorGeometry(4, 0.0, math.pi)
    with pytest.raises(GasbenchError, match="field of view"):
        SensorGeometry(4, 5.0, math.radians(361))
    with pytest.raises(GasbenchError, match="headings"):
        SensorGeometry(0, 5.0, math.pi)
    with pytest.raises(GasbenchError, match="no free cell"):
        build_candidates(from_ascii("##\n##"), SensorGeometry(4, 2.0, math.pi))


# -- properties ----------------------------------------------------------------------

masks = st.integers(min_value=0, max_value=2**36 - 1).map(
    lambda bits: np.array([(bits >> i) & 1 for i in range(36)], dtype=bool).reshape(6, 6)
)
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _grid(mask: np.ndarray) -> OccupancyGrid:
    mask = mask.copy()
    mask[0, 0] = False  # at least one free cell
    return OccupancyGrid(mask, np.zeros_like(mask), 1.0)


def _dense_by_cell(c, headings: int) -> np.ndarray:
    """(n_free, n_free) bool: cell j sees cell i from some heading."""
    V = c.V.toarray().reshape(c.n_free, c.n_free, headings)
    return V.any(axis=2)


@SETTINGS
@given(masks, st.floats(1.0, 5.0))
def test_full_circle_visibility_is_symmetric(mask, radius):
    c = build_candidates(_grid(mask), SensorGeometry(1, radius, 2 * math.pi))
    S = c.V.toarray()
    assert np.array_equal(S, S.T)


@SETTINGS
@given(masks, st.floats(1.0, 5.0), st.sampled_from([45.0, 90.0, 180.0]), st.integers(1, 8))
def test_no_seen_cell_outside_the_sector(mask, radius, fov_deg, headings):
    c = build_candidates(_grid(mask), SensorGeometry(headings, radius, math.radians(fov_deg)))
    coo = c.V.tocoo()
    tgt, cand = coo.row, coo.col
    d = c.cells[tgt] - c.cells[c.cell[cand]]
    own = (d == 0).all(1)
    dist = np.hypot(d[:, 0], d[:, 1])
    bearing = np.arctan2(d[:, 0], d[:, 1])
    diff = np.abs((bearing - c.angle(cand) + math.pi) % (2 * math.pi) - math.pi)
    assert (dist[~own] <= radius + 1e-9).all()
    assert (diff[~own] <= math.radians(fov_deg) / 2 + 1e-9).all()


@SETTINGS
@given(masks, st.integers(0, 35))
def test_adding_an_obstacle_never_adds_visibility(mask, k):
    base = _grid(mask)
    r, col = divmod(k, 6)
    if (r, col) == (0, 0) or base.occupied[r, col]:
        return
    more = base.occupied.copy()
    more[r, col] = True
    g2 = OccupancyGrid(more, np.zeros_like(more), 1.0)
    geom = SensorGeometry(4, 4.0, math.radians(120))
    a = _dense_by_cell(build_candidates(base, geom), 4)
    b = _dense_by_cell(build_candidates(g2, geom), 4)
    # map b's free cells into a's indexing
    cells_a = {tuple(x): i for i, x in enumerate(np.argwhere(base.free).tolist())}
    idx = np.array([cells_a[tuple(x)] for x in np.argwhere(g2.free).tolist()])
    assert not (b & ~a[np.ix_(idx, idx)]).any()


def test_a_cell_no_candidate_sees_is_named():
    import dataclasses

    import scipy.sparse as sp

    from gasbench.candidates import check_coverable
    from gasbench.errors import InfeasibleError

    c = build_candidates(from_ascii("...\n..."), SensorGeometry(4, 1.5, math.radians(90)))
    check_coverable(c)  # the own-cell rule: every free cell is seen
    vt = c.VT.tolil()
    vt[:, 2] = False  # nobody sees free cell 2 any more
    blind = dataclasses.replace(c, VT=sp.csr_matrix(vt))
    r, col = c.cells[2]
    with pytest.raises(InfeasibleError, match=rf"\(row {r}, col {col}\)"):
        check_coverable(blind)


def test_radius_below_one_cell_sees_only_the_own_cell():
    g = from_ascii("...\n.#.")
    c = build_candidates(g, SensorGeometry(4, 0.5, math.pi))
    assert c.V.shape == (5, 20)
    assert np.array_equal(c.V.toarray(), np.repeat(np.eye(5, dtype=bool), 4, axis=1))
    # a blind zone that hides every cell in range leaves them unseen, and says which
    blind = build_candidates(g, SensorGeometry(4, 1.2, math.pi, min_range_cells=1.1))
    assert blind.V.nnz == 0
    with pytest.raises(InfeasibleError, match=r"5 free cell\(s\) seen by no candidate: \(row 0, col 0\)"):
        check_coverable(blind)


def test_a_radius_from_metres_that_rounds_below_a_whole_cell_still_reaches_it():
    # 0.3 m / 0.1 m is 2.9999999999999996 cells: the cell 3 away lies on the sector's
    # boundary (inclusive up to 1e-9) and is seen, as the reference sees it
    geom = SensorGeometry(1, 0.3 / 0.1, math.radians(10))
    assert geom.radius_cells < 3
    g = from_ascii(".....")
    c = build_candidates(g, geom)
    assert sorted(c.seen_by(0).tolist()) == [0, 1, 2, 3]
    assert np.array_equal(c.V.toarray(), visibility_reference(g, geom))


def test_a_zero_field_of_view_is_an_error():
    with pytest.raises(GasbenchError, match="field of view must be in"):
        SensorGeometry(4, 5.0, 0.0)


@pytest.mark.parametrize("chunk_rows", [1, 7, 50])
def test_the_blocking_or_in_small_chunks_gives_the_same_matrix(monkeypatch, chunk_rows):
    """Large maps OR their blocking rows in chunks; chunks of a few rows (some smaller than
    one offset's crossing list) must give the matrix of the reference."""
    import gasbench.candidates as cand

    g = random_map(9, 0.2, seed=2, connected=False)
    geom = SensorGeometry(4, 5.0, math.radians(180))
    words = (g.shape[0] * g.shape[1] + 63) // 64
    monkeypatch.setattr(cand, "_OR_CHUNK_BYTES", chunk_rows * 8 * words)
    assert np.array_equal(build_candidates(g, geom).V.toarray(), visibility_reference(g, geom))


def test_uncovered_lists_exactly_the_cells_no_selected_candidate_sees():
    c = build_candidates(random_map(6, 0.2, seed=3), SensorGeometry(4, 2.5, math.radians(90)))
    dense = c.V.toarray()
    rng = np.random.default_rng(0)
    for k in (1, 2, 5, 12):
        sel = rng.choice(c.n, size=k, replace=False)
        expected = np.flatnonzero(~dense[:, sel].any(axis=1))
        assert c.uncovered(sel).tolist() == expected.tolist()
        assert c.covers_all(sel) == (expected.size == 0)
    assert c.uncovered(np.zeros(0, dtype=int)).tolist() == list(range(c.n_free))
