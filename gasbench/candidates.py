"""Candidate sensing configurations and the visibility matrix V (paper §III).

A *candidate* is a pose (free cell, heading) that scans a circular sector of radius
``r`` and angle ``phi`` centred on the heading.  Cell *k* is **visible** from candidate
*c* when

1. the centre of *k* lies in the sector: distance ``<= r`` and bearing within
   ``phi/2`` of the heading, both inclusive up to 1e-9 (boundary cells count);
2. the segment between the two cell centres crosses no blocking cell (occupied, and
   unknown unless ``unknown_blocks=False``).  *Crossing* means passing through the
   cell's open interior (exact grid traversal, every such cell, not Bresenham).
   **Corner rule:** a segment passing exactly through a grid corner touches the two
   cells there that are off its path only at a point; it is blocked there if *either*
   is blocking.  A laser beam has a finite width and a ray grazing an obstacle's
   corner may hit it, so visibility through a corner is not claimed (conservative,
   and consistent with the ray casts of the simulation);
3. *k* is free.  The configuration's own cell is always visible, unless a blind zone
   (``min_range_cells``) leaves out the cells closer than it.

Headings are ``2*pi*h/n_headings`` for ``h = 0..n-1``, counter-clockwise from +x
(east); cell offsets ``(dr, dc)`` have bearing ``atan2(dr, dc)`` because rows grow
with y (see :mod:`gasbench.grid`).

Implementation: the set of cells a segment crosses depends only on the offset between
its end cells, so the crossing lists are computed once per radius (exact integer
arithmetic).  For every offset and every source cell at once, "some crossed cell
blocks" is an OR over shifted copies of the blocking layer, done on bit-packed rows
(64 source cells per machine word).  No per-cell Python loop.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import numpy as np
import scipy.sparse as sp

from gasbench.errors import GasbenchError, InfeasibleError
from gasbench.grid import OccupancyGrid

__all__ = ["Candidates", "SensorGeometry", "build_candidates", "crossings", "sector_offsets"]

_EPS = 1e-9
#: Bytes of gathered packed rows per chunk of the blocking OR in :func:`build_candidates`.
_OR_CHUNK_BYTES = 64 << 20


@dataclasses.dataclass(frozen=True)
class SensorGeometry:
    """The sensing footprint in grid units.

    Attributes:
        n_headings: number of headings |Θ| (>= 1), evenly spaced from 0 rad.
        radius_cells: sensing radius r [cells] (> 0).
        fov: sector angle φ [rad], in (0, 2π].
        unknown_blocks: whether unknown cells block the beam.
        min_range_cells: blind zone [cells], >= 0 and < ``radius_cells``: cells whose
            centre is closer than this to the configuration's are not seen.  0 (the
            paper's model) sees the own cell; 1 leaves out the cell under the robot.
    """

    n_headings: int
    radius_cells: float
    fov: float
    unknown_blocks: bool = True
    min_range_cells: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.n_headings, int) or self.n_headings < 1:
            raise GasbenchError(f"number of headings must be a whole number >= 1, got {self.n_headings!r}")
        if not (self.radius_cells > 0 and math.isfinite(self.radius_cells)):
            raise GasbenchError(f"sensing radius must be > 0, got {self.radius_cells!r} cells")
        if not (0 <= self.min_range_cells < self.radius_cells):
            raise GasbenchError(
                f"minimum range must be >= 0 and below the sensing radius {self.radius_cells:g} cells, "
                f"got {self.min_range_cells!r} cells"
            )
        if not (0 < self.fov <= 2 * math.pi + _EPS):
            raise GasbenchError(
                f"field of view must be in (0°, 360°], got {math.degrees(self.fov):g}°"
            )

    @property
    def headings(self) -> np.ndarray:
        """Heading angles [rad]."""
        return 2 * math.pi * np.arange(self.n_headings) / self.n_headings


@dataclasses.dataclass(frozen=True, eq=False)
class Candidates:
    """All candidate configurations of a grid and what each one sees.

    Attributes:
        cells: ``(n_free, 2)`` (row, col) of the free cells; row *i* of ``V`` is cell *i*.
        cell: ``(n,)`` free-cell index of each candidate's position.
        heading: ``(n,)`` heading index of each candidate (angle ``geometry.headings[h]``).
        VT: ``(n, n_free)`` CSR bool, row *c* lists the cells candidate *c* sees (its own
            cell first, then by distance); ``V = VT.T`` is the paper's visibility matrix.
        geometry: the sensor footprint used.
        shape: grid shape (rows, cols).
        build_seconds: wall time to build V [s].

    Candidate ``c`` sits at free cell ``c // n_headings`` with heading ``c % n_headings``.
    """

    cells: np.ndarray
    cell: np.ndarray
    heading: np.ndarray
    VT: sp.csr_matrix
    geometry: SensorGeometry
    shape: tuple[int, int]
    build_seconds: float = 0.0

    @property
    def n(self) -> int:
        """Number of candidates."""
        return int(self.cell.size)

    @property
    def n_free(self) -> int:
        return int(self.cells.shape[0])

    def rowcol(self, c: np.ndarray | int) -> np.ndarray:
        """(row, col) of candidates' cells."""
        return self.cells[self.cell[c]]

    def angle(self, c: np.ndarray | int) -> np.ndarray:
        """Heading angle [rad] of candidates."""
        return self.geometry.headings[self.heading[c]]

    @functools.cached_property
    def V(self) -> sp.csr_matrix:
        """``(n_free, n)`` CSR bool visibility matrix, ``V[k, c]`` = cell k seen by c."""
        V = self.VT.T.tocsr()
        V.sort_indices()
        return V

    @property
    def nnz(self) -> int:
        """Number of (cell, candidate) visibility pairs."""
        return int(self.VT.nnz)

    def seen_by(self, c: int) -> np.ndarray:
        """Free-cell indices seen by candidate ``c``."""
        vt = self.VT
        return vt.indices[vt.indptr[c] : vt.indptr[c + 1]]

    def covers_all(self, selected: np.ndarray) -> bool:
        """Whether the candidates ``selected`` together see every free cell."""
        sel = np.asarray(selected, dtype=int)
        if sel.size == 0:
            return self.n_free == 0
        return bool((self.V[:, sel].sum(axis=1).A1 > 0).all())

    def uncovered(self, selected: np.ndarray) -> np.ndarray:
        """Free-cell indices not seen by any of ``selected``."""
        sel = np.asarray(selected, dtype=int)
        seen = np.zeros(self.n_free, dtype=bool)
        if sel.size:
            vt = self.VT[sel]
            seen[vt.indices] = True
        return np.flatnonzero(~seen)

    def to_npz(self, path: str) -> None:
        """Save V and the candidate table.

        Layout (``numpy.load``): ``V_data, V_indices, V_indptr, V_shape`` (CSR of V,
        free cells x candidates); ``cells`` (n_free, 2) row, col; ``candidate_row``,
        ``candidate_col``, ``candidate_heading_rad`` (n,); ``radius_cells``, ``fov_rad``,
        ``n_headings``, ``min_range_cells`` scalars.
        """
        rc = self.rowcol(np.arange(self.n))
        np.savez_compressed(
            path,
            V_data=self.V.data, V_indices=self.V.indices, V_indptr=self.V.indptr,
            V_shape=np.array(self.V.shape), cells=self.cells,
            candidate_row=rc[:, 0], candidate_col=rc[:, 1],
            candidate_heading_rad=self.angle(np.arange(self.n)),
            radius_cells=self.geometry.radius_cells, fov_rad=self.geometry.fov,
            n_headings=self.geometry.n_headings, min_range_cells=self.geometry.min_range_cells,
        )


# -- translation-invariant geometry ------------------------------------------------

def _segment_crossings(dr: int, dc: int) -> tuple[list[tuple[int, int]], list[tuple[int, int, int, int]]]:
    """Cells crossed by the segment from the centre of (0,0) to the centre of (dr, dc).

    Returns (interior cells strictly between the end cells, corner pairs).  Cell (i, j)
    is the open square ``(i-1/2, i+1/2) x (j-1/2, j+1/2)``; the segment is
    ``t*(dr, dc)``, t in [0, 1].  Boundary crossings happen at ``t = (2m+1)/(2|d|)``;
    comparing them as integers ``(2m+1)*|other|`` is exact, so a simultaneous crossing
    (the segment through a corner) is detected exactly and recorded as the pair of
    cells it skips.
    """
    sr, sc = (1 if dr > 0 else -1), (1 if dc > 0 else -1)
    ar, ac = abs(dr), abs(dc)
    i = j = 0
    mr = mc = 0  # crossings made so far along rows / cols
    cells: list[tuple[int, int]] = []
    corners: list[tuple[int, int, int, int]] = []
    while (i, j) != (dr, dc):
        # next crossing times as numerators over the common denominator 2*ar*ac
        tr = (2 * mr + 1) * ac if mr < ar else None
        tc = (2 * mc + 1) * ar if mc < ac else None
        if tc is None or (tr is not None and tr < tc):
            i += sr
            mr += 1
        elif tr is None or tc < tr:
            j += sc
            mc += 1
        else:  # through a corner: skip the cells (i+sr, j) and (i, j+sc)
            corners.append((i + sr, j, i, j + sc))
            i += sr
            j += sc
            mr += 1
            mc += 1
        if (i, j) != (dr, dc):
            cells.append((i, j))
    return cells, corners


@dataclasses.dataclass(frozen=True)
class _Crossings:
    offsets: np.ndarray       # (m, 2) int (dr, dc), the disk, (0, 0) excluded
    bearing: np.ndarray       # (m,) [rad]
    cell_ptr: np.ndarray      # (m+1,) into cell_off
    cell_off: np.ndarray      # (K, 2) crossed-cell offsets
    corner_ptr: np.ndarray    # (m+1,) into corner_off
    corner_off: np.ndarray    # (C, 4) pairs of offsets (dr1, dc1, dr2, dc2)


@functools.lru_cache(maxsize=8)
def crossings(radius_cells: float) -> _Crossings:
    """Crossing lists for every offset within ``radius_cells`` (cached per radius)."""
    R = math.floor(radius_cells + _EPS)
    rr, cc = np.mgrid[-R : R + 1, -R : R + 1]
    inside = (rr**2 + cc**2 <= radius_cells**2 + _EPS) & ~((rr == 0) & (cc == 0))
    offsets = np.stack([rr[inside], cc[inside]], axis=1)
    # Sort by distance so near offsets come first (nicer memory access, stable order).
    order = np.lexsort((offsets[:, 1], offsets[:, 0], (offsets**2).sum(1)))
    offsets = offsets[order]
    cell_ptr, corner_ptr = [0], [0]
    cell_off: list[tuple[int, int]] = []
    corner_off: list[tuple[int, int, int, int]] = []
    for dr, dc in offsets.tolist():
        cells, corners = _segment_crossings(dr, dc)
        cell_off.extend(cells)
        corner_off.extend(corners)
        cell_ptr.append(len(cell_off))
        corner_ptr.append(len(corner_off))
    return _Crossings(
        offsets=offsets,
        bearing=np.arctan2(offsets[:, 0], offsets[:, 1]),
        cell_ptr=np.asarray(cell_ptr), cell_off=np.asarray(cell_off, dtype=int).reshape(-1, 2),
        corner_ptr=np.asarray(corner_ptr), corner_off=np.asarray(corner_off, dtype=int).reshape(-1, 4),
    )


def sector_offsets(geometry: SensorGeometry, heading: int) -> np.ndarray:
    """Bool mask over ``crossings(r).offsets``: which offsets lie in heading's sector."""
    cr = crossings(geometry.radius_cells)
    theta = geometry.headings[heading]
    diff = np.abs((cr.bearing - theta + math.pi) % (2 * math.pi) - math.pi)
    far = (cr.offsets**2).sum(axis=1) >= geometry.min_range_cells**2 - _EPS
    return (diff <= geometry.fov / 2 + _EPS) & far


# -- the visibility matrix -----------------------------------------------------------

def _packed_shifts(layer: np.ndarray, offsets: np.ndarray, pad: int, fill: bool) -> np.ndarray:
    """For each offset (dr, dc): ``layer[r+dr, c+dc]`` for all cells, bit-packed.

    Returns ``(len(offsets), words)`` uint64; out-of-grid cells read ``fill``.
    """
    rows, cols = layer.shape
    padded = np.full((rows + 2 * pad, cols + 2 * pad), fill, dtype=bool)
    padded[pad : pad + rows, pad : pad + cols] = layer
    n = rows * cols
    words = (n + 63) // 64
    out = np.zeros((len(offsets), words * 8), dtype=np.uint8)
    nbytes = (n + 7) // 8
    for k, (dr, dc) in enumerate(offsets.tolist()):
        block = padded[pad + dr : pad + dr + rows, pad + dc : pad + dc + cols]
        out[k, :nbytes] = np.packbits(block, bitorder="little")
    return out.view(np.uint64)


def build_memory(grid: OccupancyGrid, geometry: SensorGeometry) -> tuple[float, float]:
    """(least, most) bytes :func:`build_candidates` needs, estimated without building.

    The least is its visibility table, one byte per (cell offset in range, map cell) plus
    the bit-packed blocking rows; the most adds V as if every free cell in range of a
    candidate were visible (V's entries cost about 21 bytes each while it is assembled).
    Measured peaks lie between the two (``gasbench bench visibility``, 200 x 200, r = 30
    cells, φ = 180°: 121 and 3791 MiB estimated, 631 MiB measured)."""
    rows, cols = grid.shape
    r = min(geometry.radius_cells, math.hypot(rows, cols))
    disc = math.pi * r * r
    sector = disc * min(1.0, geometry.fov / (2 * math.pi))
    in_range = min(disc, geometry.n_headings * sector)  # offsets in some sector
    least = in_range * rows * cols * (1 + 1 / 8)
    free_share = grid.n_free / max(1, rows * cols)
    most = least + 21.0 * grid.n_free * geometry.n_headings * min(sector, rows * cols) * free_share
    return least, most


def build_candidates(grid: OccupancyGrid, geometry: SensorGeometry) -> Candidates:
    """Candidates (every free cell x every heading) and their visibility matrix.

    Raises:
        GasbenchError: the grid has no free cell.
    """
    t0 = time.perf_counter()
    free = grid.free
    if not free.any():
        raise GasbenchError(f"map {grid.source or '(grid)'} has no free cell to plan on")
    rows, cols = grid.shape
    n_cells = rows * cols
    blocks = grid.occupied | (grid.unknown if geometry.unknown_blocks else False)
    # No two cell centres are further apart than the grid's diagonal: a larger radius
    # sees what the diagonal sees, and only costs crossing lists (a 1e6-cell radius would
    # need terabytes).  The returned candidates keep the requested geometry.
    reach = math.hypot(rows - 1, cols - 1) + 1.0
    work = (dataclasses.replace(geometry, radius_cells=max(reach, geometry.min_range_cells + 1.0))
            if geometry.radius_cells > reach else geometry)
    cr = crossings(work.radius_cells)
    R = math.floor(work.radius_cells + _EPS)
    H = geometry.n_headings
    in_sector = np.stack([sector_offsets(work, h) for h in range(H)])  # (H, m)
    used = in_sector.any(axis=0)
    idx_used = np.flatnonzero(used)

    # Table of packed rows: blocking shifts, corner-pair ANDs, and "target not free".
    uniq_cells, cell_inv = np.unique(cr.cell_off, axis=0, return_inverse=True)
    cell_inv = cell_inv.reshape(-1)
    block_rows = _packed_shifts(blocks, uniq_cells, R, fill=True)
    if len(cr.corner_off):
        uniq_corners, corner_inv = np.unique(cr.corner_off, axis=0, return_inverse=True)
        corner_inv = corner_inv.reshape(-1)
        a = _packed_shifts(blocks, uniq_corners[:, :2], R, fill=True)
        b = _packed_shifts(blocks, uniq_corners[:, 2:], R, fill=True)
        corner_rows = a | b  # the corner rule: either cell at the corner blocks
    else:
        uniq_corners = np.zeros((0, 4), dtype=int)
        corner_inv = np.zeros(0, dtype=int)
        corner_rows = np.zeros((0, block_rows.shape[1]), dtype=np.uint64)
    target_rows = _packed_shifts(~free, cr.offsets[idx_used], R, fill=True)
    table = np.concatenate([block_rows, corner_rows, target_rows])
    base_corner = len(block_rows)
    base_target = base_corner + len(corner_rows)

    # Reference lists: for used offset u, its crossed cells, corner pairs and target.
    refs, ptr = [], [0]
    for u_i, o in enumerate(idx_used.tolist()):
        cells = cell_inv[cr.cell_ptr[o] : cr.cell_ptr[o + 1]]
        corners = base_corner + corner_inv[cr.corner_ptr[o] : cr.corner_ptr[o + 1]]
        refs.append(cells)
        refs.append(corners)
        refs.append(np.array([base_target + u_i]))
        ptr.append(ptr[-1] + len(cells) + len(corners) + 1)
    ref = np.concatenate(refs).astype(np.intp) if refs else np.zeros(0, dtype=np.intp)  # r < 1 cell: own cell only

    # blocked[u] = OR of the referenced rows, in chunks of ~_OR_CHUNK_BYTES of gathered rows.
    ptr_full = np.asarray(ptr, dtype=np.intp)
    m_used = len(idx_used)
    blocked = np.empty((m_used, table.shape[1]), dtype=np.uint64)
    budget = max(1, _OR_CHUNK_BYTES // (8 * table.shape[1]))  # rows per chunk
    start = 0
    while start < m_used:
        stop = int(np.searchsorted(ptr_full, ptr_full[start] + budget, side="right")) - 1
        stop = min(max(stop, start + 1), m_used)
        seg = ref[ptr_full[start] : ptr_full[stop]]
        blocked[start:stop] = np.bitwise_or.reduceat(table[seg], ptr_full[start:stop] - ptr_full[start], axis=0)
        start = stop
    visible = ~np.unpackbits(blocked.view(np.uint8), axis=1, count=n_cells, bitorder="little").astype(bool)
    visible &= free.reshape(1, -1)  # the source cell must be free too

    # Assemble V^T (candidates x free cells) row by row: candidate s*H + h lists its
    # own cell first (unless it lies in the blind zone), then the visible cells in order
    # of distance.
    first = 1 if geometry.min_range_cells <= 0 else 0
    free_flat = np.flatnonzero(free.reshape(-1))
    n_free = free_flat.size
    free_index = np.full(n_cells, -1, dtype=np.int32)
    free_index[free_flat] = np.arange(n_free, dtype=np.int32)
    off_flat = cr.offsets[idx_used, 0] * cols + cr.offsets[idx_used, 1]
    per_heading = []
    counts = np.full((n_free, H), first, dtype=np.int64)  # the own cell
    for h in range(H):
        u_sel = np.flatnonzero(in_sector[h, idx_used])
        vis_t = np.ascontiguousarray(visible[u_sel][:, free_flat].T)  # (n_free, m_h)
        flat = np.flatnonzero(vis_t)
        src, uu = np.divmod(flat, u_sel.size)
        per_heading.append((src, free_index[free_flat[src] + off_flat[u_sel][uu]]))
        counts[:, h] += np.bincount(src, minlength=n_free)
        del vis_t, flat, uu
    del visible
    indptr = np.zeros(n_free * H + 1, dtype=np.int64)
    np.cumsum(counts.reshape(-1), out=indptr[1:])
    indices = np.empty(int(indptr[-1]), dtype=np.int32)
    row_start = indptr[:-1].reshape(n_free, H)
    if first:
        indices[row_start.reshape(-1)] = np.repeat(np.arange(n_free, dtype=np.int32), H)
    for h, (src, tgt) in enumerate(per_heading):
        # rank of each entry within its source's run (entries are sorted by source)
        run_start = np.concatenate([[0], np.cumsum(counts[:, h] - first)[:-1]])
        rank = np.arange(src.size) - run_start[src]
        indices[row_start[src, h] + first + rank] = tgt
    VT = sp.csr_matrix(
        (np.ones(indices.size, dtype=bool), indices, indptr), shape=(n_free * H, n_free)
    )
    VT.has_sorted_indices = False
    return Candidates(
        cells=np.argwhere(free), cell=np.repeat(np.arange(n_free), H),
        heading=np.tile(np.arange(H), n_free), VT=VT,
        geometry=geometry, shape=(rows, cols), build_seconds=time.perf_counter() - t0,
    )


def check_coverable(cands: Candidates) -> None:
    """Raise :class:`InfeasibleError` naming free cells that no candidate sees.

    (With the own-cell rule every free cell is seen by its own candidates, so this only
    fires with a blind zone, ``min_range_cells`` > 0, which leaves the own cell out, or
    for externally restricted candidate sets.)
    """
    counts = np.diff(cands.V.indptr)
    bad = np.flatnonzero(counts == 0)
    if bad.size:
        where = ", ".join(f"(row {r}, col {c})" for r, c in cands.cells[bad[:5]].tolist())
        more = f" and {bad.size - 5} more" if bad.size > 5 else ""
        raise InfeasibleError(f"{bad.size} free cell(s) seen by no candidate: {where}{more}")
