"""The pose graph (paper Fig. 3) and shortest paths between robot poses.

Nodes are poses (free cell, heading): node ``i * H + h`` is free cell *i* (the row-major
free-cell index of :mod:`gasbench.candidates`) at heading *h* — the same number as the
candidate at that pose.  Edges (directed):

* **rotate** by one heading step either way, cost ``t_r`` [s];
* **move forward** to the neighbouring cell in the heading direction, cost ``t_c`` [s]
  (``√2·t_c`` for a diagonal heading).  Headings that are not a multiple of 45° have no
  forward move.  A diagonal move needs both cells beside it free (no corner cutting).

Shortest paths use :func:`scipy.sparse.csgraph.dijkstra` with path reconstruction.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from gasbench.errors import GasbenchError
from gasbench.grid import OccupancyGrid

__all__ = ["PoseGraph", "build_pose_graph", "heading_index"]


@dataclasses.dataclass(frozen=True, eq=False)
class PoseGraph:
    """Directed pose graph of a grid.

    Attributes:
        cells: ``(n_free, 2)`` (row, col) of the free cells.
        n_headings: |Θ|.
        graph: ``(n_nodes, n_nodes)`` CSR of edge costs [s].
        move_time: t_c per cell [s].
        rotate_time: t_r per heading step [s].
    """

    cells: np.ndarray
    n_headings: int
    graph: sp.csr_matrix
    move_time: float
    rotate_time: float

    @property
    def n_nodes(self) -> int:
        return int(self.graph.shape[0])

    def node(self, cell_index: int, heading: int) -> int:
        return int(cell_index) * self.n_headings + int(heading)

    def pose(self, node: int) -> tuple[int, int, int]:
        """(row, col, heading) of a node."""
        i, h = divmod(int(node), self.n_headings)
        r, c = self.cells[i]
        return int(r), int(c), h

    def shortest(self, sources: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dijkstra from each source node: (distances [s], predecessors), each (k, n_nodes)."""
        dist, pred = csgraph.dijkstra(self.graph, directed=True, indices=np.asarray(sources, dtype=int),
                                      return_predecessors=True)
        return np.atleast_2d(dist), np.atleast_2d(pred)

    @staticmethod
    def path(pred_row: np.ndarray, source: int, target: int) -> list[int]:
        """Nodes from ``source`` to ``target`` (both included) from one predecessor row."""
        if source == target:
            return [int(source)]
        out = [int(target)]
        node = int(target)
        while node != source:
            node = int(pred_row[node])
            if node < 0:
                raise GasbenchError(f"pose-graph node {target} is not reachable from node {source} "
                                    "(node = free-cell index x headings + heading)")
            out.append(node)
        return out[::-1]

    def edge_cost(self, a: int, b: int) -> float:
        """Cost of edge a→b [s]; raises if there is no such edge."""
        row = slice(self.graph.indptr[a], self.graph.indptr[a + 1])
        hit = np.flatnonzero(self.graph.indices[row] == b)
        if hit.size == 0:
            raise GasbenchError(f"no pose-graph edge from {self.pose(a)} to {self.pose(b)}")
        return float(self.graph.data[row][hit[0]])

    def path_time(self, nodes: list[int]) -> float:
        """Total time of a walk [s], checking that every step is an edge."""
        return float(sum(self.edge_cost(a, b) for a, b in itertools.pairwise(nodes)))

    def unreachable_cells(self, start_node: int) -> np.ndarray:
        """Free-cell indices none of whose poses can be reached from ``start_node``."""
        order = csgraph.breadth_first_order(self.graph, start_node, directed=True, return_predecessors=False)
        seen = np.zeros(self.n_nodes, dtype=bool)
        seen[order] = True
        return np.flatnonzero(~seen.reshape(-1, self.n_headings).any(axis=1))


def forward_step(heading: int, n_headings: int) -> tuple[int, int] | None:
    """(Δrow, Δcol) of a forward move along ``heading`` of ``n_headings``, or ``None`` for
    a heading off the 45° lattice, along which the robot does not move."""
    theta = 2 * math.pi * heading / n_headings
    eighths = theta / (math.pi / 4)
    if abs(eighths - round(eighths)) > 1e-9:
        return None
    return round(math.sin(theta)), round(math.cos(theta))


def step_time(a: tuple[int, int, int], b: tuple[int, int, int], move_time: float, rotate_time: float) -> float:
    """The pose-graph cost of the edge a→b between poses (row, col, heading) [s]: t_r for a
    turn in place, t_c per cell moved (√2 t_c diagonally).  Does not check that it is an
    edge."""
    (r0, c0, _), (r1, c1, _) = a, b
    if (r0, c0) == (r1, c1):
        return float(rotate_time)
    return float(move_time) * math.hypot(r1 - r0, c1 - c0)


def heading_index(yaw: float, n_headings: int) -> int:
    """The heading index nearest to ``yaw`` [rad]."""
    step = 2 * math.pi / n_headings
    return round((yaw % (2 * math.pi)) / step) % n_headings


def build_pose_graph(grid: OccupancyGrid, n_headings: int, move_time: float, rotate_time: float) -> PoseGraph:
    """The pose graph of the free cells of ``grid``.

    Args:
        n_headings: |Θ| (headings at ``2πh/|Θ|``, counter-clockwise from east).
        move_time: t_c, time to move one cell forward [s].
        rotate_time: t_r, time to rotate by one heading step [s].
    """
    if n_headings < 1:
        raise GasbenchError(f"number of headings must be >= 1, got {n_headings}")
    if not (math.isfinite(move_time) and move_time > 0 and math.isfinite(rotate_time) and rotate_time >= 0):
        raise GasbenchError(f"need a finite move time > 0 s and rotate time >= 0 s, got {move_time}, {rotate_time}")
    free = grid.free
    rows, cols = grid.shape
    cells = np.argwhere(free)
    n = cells.shape[0]
    index = np.full(grid.shape, -1, dtype=np.int64)
    index[cells[:, 0], cells[:, 1]] = np.arange(n)
    H = n_headings
    src, dst, cost = [], [], []
    ids = np.arange(n)
    if H > 1:
        for h in range(H):
            for step in (1, -1):
                h2 = (h + step) % H
                if h2 == h or (H == 2 and step == -1):
                    continue
                src.append(ids * H + h)
                dst.append(ids * H + h2)
                cost.append(np.full(n, float(rotate_time)))
    for h in range(H):
        step = forward_step(h, H)
        if step is None:
            continue  # no forward move along a heading off the 45° lattice
        dr, dc = step
        r2, c2 = cells[:, 0] + dr, cells[:, 1] + dc
        ok = (r2 >= 0) & (r2 < rows) & (c2 >= 0) & (c2 < cols)
        ok[ok] &= free[r2[ok], c2[ok]]
        if dr and dc:  # diagonal: no corner cutting
            ok[ok] &= free[cells[ok, 0] + dr, cells[ok, 1]] & free[cells[ok, 0], cells[ok, 1] + dc]
        k = np.flatnonzero(ok)
        src.append(k * H + h)
        dst.append(index[r2[k], c2[k]] * H + h)
        cost.append(np.full(k.size, move_time * math.hypot(dr, dc)))
    if src:
        s, d, w = np.concatenate(src), np.concatenate(dst), np.concatenate(cost)
    else:
        s = d = np.zeros(0, dtype=np.int64)
        w = np.zeros(0)
    # zero-cost rotations would vanish in a sparse matrix: keep them as a tiny positive cost
    w = np.where(w > 0, w, 1e-12)
    graph = sp.csr_matrix((w, (s, d)), shape=(n * H, n * H))
    return PoseGraph(cells=cells, n_headings=H, graph=graph, move_time=float(move_time),
                     rotate_time=float(rotate_time))
