"""PyBullet world built from an occupancy grid: ground, box obstacles, the robot.

Obstacle cells are extruded to boxes ``obstacle_height`` [m] tall standing on the
ground (z = 0).  Neighbouring cells are merged into axis-aligned rectangles first
(:func:`merge_cells`, pure numpy) and boxes of equal size share one collision shape and
are created in one batched ``createMultiBody`` call, so building a 200 x 200 map takes
a fraction of a second.

Unknown cells are obstacles by default (``unknown_is_obstacle``), which is the
conservative reading for a gas sensing beam: an unobserved cell may block it.  They are
merged separately from occupied cells so that they keep their own colour.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from types import TracebackType
from typing import NamedTuple

import numpy as np
import pybullet as p

from gasbench.errors import GasbenchError
from gasbench.grid import OccupancyGrid
from gasbench.sim.robot import RayHits, Robot, cast_rays

__all__ = ["SNAPSHOT_VIEWS", "Camera", "CellBox", "ObstacleBox", "World", "merge_cells"]

#: Views :meth:`World.snapshot` can render.
SNAPSHOT_VIEWS = ("top", "oblique")

_OCCUPIED_RGBA = (0.55, 0.42, 0.30, 1.0)
_UNKNOWN_RGBA = (0.35, 0.38, 0.48, 1.0)
_GROUND_RGBA = (0.85, 0.85, 0.82, 1.0)
#: Ground visual margin [m] around the map and thickness [m] (collision is a plane).
_GROUND_MARGIN, _GROUND_THICKNESS = 2.0, 0.02
#: Camera axes of the snapshot views: the direction it looks in and a hint of image-up.
_VIEW_AXES = {
    "top": (np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])),
    "oblique": (np.array([math.cos(math.radians(65)) * math.cos(math.radians(90)),
                          math.cos(math.radians(65)) * math.sin(math.radians(90)),
                          -math.sin(math.radians(65))]), np.array([0.0, 0.0, 1.0])),
}
#: Radius [m] of the ring :meth:`World.snapshot` draws round the robot (a Husky is about 1 m long).
_MARK_RADIUS = 0.9


class Camera(NamedTuple):
    """A PyBullet camera: view and projection matrices (column-major, as
    ``getCameraImage`` takes them) and the image size [px]."""

    view_matrix: tuple[float, ...]
    projection_matrix: tuple[float, ...]
    width: int
    height: int

    def pixel(self, points: np.ndarray) -> np.ndarray:
        """``(n, 2)`` image (column, row) [px, from the top left] of world ``points`` ``(n, 3)`` [m]."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        view = np.asarray(self.view_matrix).reshape(4, 4).T
        proj = np.asarray(self.projection_matrix).reshape(4, 4).T
        clip = (proj @ view @ np.c_[pts, np.ones(len(pts))].T).T
        ndc = clip[:, :2] / clip[:, 3:4]
        return np.c_[(ndc[:, 0] + 1) * 0.5 * self.width, (1 - ndc[:, 1]) * 0.5 * self.height]


class CellBox(NamedTuple):
    """A rectangle of grid cells: rows ``row0 .. row0+rows-1``, cols ``col0 .. col0+cols-1``."""

    row0: int
    col0: int
    rows: int
    cols: int


class ObstacleBox(NamedTuple):
    """An obstacle box in the world: its cells, its kind and its PyBullet body id."""

    cells: CellBox
    kind: str  # "occupied" or "unknown"
    body_id: int
    center: tuple[float, float, float]  # [m]
    half_extents: tuple[float, float, float]  # [m]


def merge_cells(mask: np.ndarray) -> list[CellBox]:
    """Cover the true cells of a 2-D bool ``mask`` with disjoint axis-aligned rectangles.

    Greedy run merge: every row is split into maximal runs of true cells, and a run
    extends the rectangle above it (previous row) when both span exactly the same
    columns.  The rectangles cover exactly the true cells, never overlap, and are
    returned sorted by (row0, col0).  O(rows * cols).
    """
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise GasbenchError(f"cell mask must be 2-D (rows, cols), got shape {mask.shape}")
    mask = mask.astype(bool, copy=False)
    rows, cols = mask.shape
    padded = np.zeros((rows, cols + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    edges = np.diff(padded, axis=1)  # +1 at a run start, -1 one past its end
    boxes: list[CellBox] = []
    open_runs: dict[tuple[int, int], int] = {}  # (col0, col_end) -> row0 of the open rectangle
    for r in range(rows):
        starts = np.flatnonzero(edges[r] == 1)
        stops = np.flatnonzero(edges[r] == -1)
        runs = set(zip(starts.tolist(), stops.tolist(), strict=True))
        for key in [k for k in open_runs if k not in runs]:
            r0 = open_runs.pop(key)
            boxes.append(CellBox(r0, key[0], r - r0, key[1] - key[0]))
        for key in runs:
            open_runs.setdefault(key, r)
    for (c0, c1), r0 in open_runs.items():
        boxes.append(CellBox(r0, c0, rows - r0, c1 - c0))
    boxes.sort()
    return boxes


class World:
    """One PyBullet client holding a grid's obstacles, the ground and the robot.

    Use as a context manager::

        with World(grid) as world:
            world.robot.set_pose(x, y, yaw)
            sweep = world.robot.sweep(center=0.0, fov=math.pi / 2, step=math.radians(1), max_range=15.0)

    Args:
        grid: the map; cell (r, c) becomes a box over its footprint if obstacle.
        obstacle_height: height [m] of the obstacle boxes, > 0.
        unknown_is_obstacle: extrude unknown cells as well.
        sensor_height: beam origin height [m] above the ground.
        gui: open the PyBullet GUI instead of the headless DIRECT client.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        obstacle_height: float = 2.0,
        unknown_is_obstacle: bool = True,
        sensor_height: float = 1.0,
        gui: bool = False,
    ) -> None:
        if not isinstance(grid, OccupancyGrid):
            raise GasbenchError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        try:
            obstacle_height = float(obstacle_height)
            sensor_height = float(sensor_height)
        except (TypeError, ValueError):
            raise GasbenchError(
                f"obstacle height and sensor height must be numbers [m], got {obstacle_height!r}, {sensor_height!r}"
            ) from None
        if not (math.isfinite(obstacle_height) and obstacle_height > 0):
            raise GasbenchError(f"obstacle height must be a positive number of metres, got {obstacle_height}")
        if not (math.isfinite(sensor_height) and sensor_height > 0):
            raise GasbenchError(f"sensor height must be a positive number of metres, got {sensor_height}")
        self._grid = grid
        self._obstacle_height = obstacle_height
        self._unknown_is_obstacle = bool(unknown_is_obstacle)
        self._sensor_height = sensor_height
        self._gui = bool(gui)
        self._client: int | None = None
        self._robot: Robot | None = None
        self._ground_id = -1
        self._boxes: tuple[ObstacleBox, ...] = ()
        self._build_seconds = math.nan

    # -- lifetime ----------------------------------------------------------------------
    def __enter__(self) -> World:
        if self.is_connected:
            raise RuntimeError("World is already open; a World can be entered once at a time")
        t0 = time.perf_counter()
        client = p.connect(p.GUI if self._gui else p.DIRECT)
        if client < 0:
            raise RuntimeError("could not connect to PyBullet" + (" (GUI needs a display)" if self._gui else ""))
        self._client = client
        try:
            if self._gui:
                p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 0, physicsClientId=client)
            p.setGravity(0.0, 0.0, -9.81, physicsClientId=client)
            self._ground_id = self._build_ground()
            boxes = self._build_obstacles(self._grid.occupied, "occupied", _OCCUPIED_RGBA)
            if self._unknown_is_obstacle:
                boxes += self._build_obstacles(self._grid.unknown, "unknown", _UNKNOWN_RGBA)
            self._boxes = tuple(boxes)
            self._robot = Robot(client, sensor_height=self._sensor_height, ground_id=self._ground_id)
            self._robot.set_pose(*self._start_position(), 0.0)
            if self._gui:
                p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1, physicsClientId=client)
        except BaseException:
            self.close()
            raise
        self._build_seconds = time.perf_counter() - t0
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect the client (idempotent)."""
        if self._client is not None:
            if p.isConnected(physicsClientId=self._client):
                p.disconnect(physicsClientId=self._client)
            self._client = None
            self._robot = None
            self._ground_id = -1
            self._boxes = ()

    @property
    def is_connected(self) -> bool:
        return self._client is not None and bool(p.isConnected(physicsClientId=self._client))

    # -- properties --------------------------------------------------------------------
    @property
    def client(self) -> int:
        """PyBullet physics client id (only while the world is open)."""
        return self._require_open()

    @property
    def robot(self) -> Robot:
        self._require_open()
        assert self._robot is not None
        return self._robot

    @property
    def ground_id(self) -> int:
        self._require_open()
        return self._ground_id

    @property
    def obstacle_ids(self) -> tuple[int, ...]:
        """Body ids of all obstacle boxes (occupied first, then unknown)."""
        self._require_open()
        return tuple(b.body_id for b in self._boxes)

    @property
    def boxes(self) -> tuple[ObstacleBox, ...]:
        """The obstacle boxes with their cells and geometry."""
        self._require_open()
        return self._boxes

    @property
    def grid(self) -> OccupancyGrid:
        return self._grid

    @property
    def obstacle_height(self) -> float:
        """Obstacle box height [m]."""
        return self._obstacle_height

    @property
    def build_seconds(self) -> float:
        """Wall time [s] of the last ``__enter__`` (connect + build), NaN before."""
        return self._build_seconds

    # -- queries -----------------------------------------------------------------------
    def cast_rays(self, origins: np.ndarray, ends: np.ndarray, num_threads: int = 1) -> RayHits:
        """First hits of rays ``origins[i] -> ends[i]`` [m], ignoring the robot."""
        return cast_rays(self._require_open(), origins, ends, num_threads=num_threads)

    def camera(self, view: str = "top", width: int = 640, height: int | None = 480) -> Camera:
        """A camera that frames the map tightly: its extent, from the ground to the
        obstacle tops, fills the image to a 2 % border along its longer image side.

        Args:
            view: ``"top"`` (plan view, north up) or ``"oblique"`` (from the south, 65 deg
                down, north up: wall faces towards the south show).
            width, height: image size [px]; ``height=None`` takes the height the framed
                map needs at that width (at most 8192 px).  Given both, the map is
                centred and the other side gets a wider border.
        """
        client = self._require_open()
        if view not in SNAPSHOT_VIEWS:
            raise GasbenchError(f"snapshot view '{view}' not one of {list(SNAPSHOT_VIEWS)}")
        fitted = height is None
        if not (isinstance(width, int) and (fitted or isinstance(height, int)) and 0 < width <= 8192
                and (fitted or 0 < height <= 8192)):
            raise GasbenchError(f"snapshot size must be whole pixels in 1..8192, got {width}x{height}")
        xmin, xmax, ymin, ymax = self._grid.extent
        corners = np.array([(x, y, z) for x in (xmin, xmax) for y in (ymin, ymax)
                            for z in (0.0, self._obstacle_height)])
        target = corners.mean(axis=0)
        forward, up_hint = _VIEW_AXES[view]
        right = np.cross(forward, up_hint)
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        # far enough for a mild perspective; the frustum, not the distance, frames the map
        eye = target - 4.0 * np.linalg.norm(corners[-1] - corners[0]) * forward
        rel = corners - eye
        depth = rel @ forward
        tx, ty = (rel @ right) / depth, (rel @ up) / depth  # tangents of the corners' directions
        left, right_t, bottom, top = tx.min(), tx.max(), ty.min(), ty.max()
        border = 0.02 * max(right_t - left, top - bottom)
        left, right_t, bottom, top = left - border, right_t + border, bottom - border, top + border
        if fitted:
            height = max(1, min(8192, round(width * (top - bottom) / (right_t - left))))
        aspect = width / height
        if (right_t - left) / (top - bottom) < aspect:  # widen the narrower side about its centre
            mid, half = 0.5 * (left + right_t), 0.5 * aspect * (top - bottom)
            left, right_t = mid - half, mid + half
        else:
            mid, half = 0.5 * (bottom + top), 0.5 * (right_t - left) / aspect
            bottom, top = mid - half, mid + half
        near, far = 0.5 * depth.min(), 1.5 * depth.max()
        view_m = p.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist(), physicsClientId=client)
        proj_m = p.computeProjectionMatrix(left * near, right_t * near, bottom * near, top * near, near, far,
                                           physicsClientId=client)
        return Camera(tuple(view_m), tuple(proj_m), width, int(height))

    def snapshot(self, path: str | Path, width: int = 640, height: int | None = 480, view: str = "top",
                 mark_robot: bool = True) -> Path:
        """Render the world with the TinyRenderer (works headless) and save a PNG.

        Args:
            path: output file (``.png``); parent folders are created.
            width, height, view: the :meth:`camera` (``height=None``: as the map needs).
            mark_robot: draw a red ring round the robot, which is small on a large map.
        """
        client = self._require_open()
        cam = self.camera(view, width, height)
        _, _, rgba, _, _ = p.getCameraImage(
            cam.width, cam.height, cam.view_matrix, cam.projection_matrix, renderer=p.ER_TINY_RENDERER,
            physicsClientId=client,
        )
        image = np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)[:, :, :3]
        from PIL import Image, ImageDraw  # matplotlib dependency; only needed for snapshots

        picture = Image.fromarray(image)
        if mark_robot:
            pose = self.robot.pose
            centre = np.array([pose.x, pose.y, 0.5 * self._sensor_height])
            (c0, r0), (c1, r1) = cam.pixel(np.array([centre, centre + np.array([_MARK_RADIUS, 0.0, 0.0])]))
            radius = max(10.0, math.hypot(c1 - c0, r1 - r0))
            ImageDraw.Draw(picture).ellipse((c0 - radius, r0 - radius, c0 + radius, r0 + radius),
                                            outline=(220, 20, 20), width=max(2, round(radius / 6)))
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        picture.save(path, format="PNG")
        return path

    # -- construction ------------------------------------------------------------------
    def _require_open(self) -> int:
        if self._client is None:
            raise RuntimeError("World is not open; use it as a context manager: `with World(grid) as world:`")
        return self._client

    def _build_ground(self) -> int:
        """Infinite collision plane at z = 0 with a finite box visual under the map."""
        client = self._require_open()
        xmin, xmax, ymin, ymax = self._grid.extent
        half = (
            0.5 * (xmax - xmin) + _GROUND_MARGIN,
            0.5 * (ymax - ymin) + _GROUND_MARGIN,
            0.5 * _GROUND_THICKNESS,
        )
        col = p.createCollisionShape(p.GEOM_PLANE, planeNormal=(0.0, 0.0, 1.0), physicsClientId=client)
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, visualFramePosition=(0.0, 0.0, -half[2]),
            rgbaColor=_GROUND_RGBA, physicsClientId=client,
        )
        return p.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
            basePosition=(0.5 * (xmin + xmax), 0.5 * (ymin + ymax), 0.0), physicsClientId=client,
        )

    def _build_obstacles(self, mask: np.ndarray, kind: str, rgba: tuple[float, ...]) -> list[ObstacleBox]:
        """Merge ``mask`` into boxes; one shared shape and one batched call per box size."""
        client = self._require_open()
        s = self._grid.cell_size
        ox, oy = self._grid.origin
        hz = 0.5 * self._obstacle_height
        by_size: dict[tuple[int, int], list[CellBox]] = {}
        for box in merge_cells(mask):
            by_size.setdefault((box.rows, box.cols), []).append(box)
        out: list[ObstacleBox] = []
        for (n_rows, n_cols), cell_boxes in sorted(by_size.items()):
            half = (0.5 * n_cols * s, 0.5 * n_rows * s, hz)
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=client)
            centers = [
                (ox + (b.col0 + 0.5 * b.cols) * s, oy + (b.row0 + 0.5 * b.rows) * s, hz) for b in cell_boxes
            ]
            if len(centers) == 1:
                ids: tuple[int, ...] = (
                    p.createMultiBody(
                        baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                        basePosition=centers[0], physicsClientId=client,
                    ),
                )
            else:
                ids = tuple(
                    p.createMultiBody(
                        baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                        batchPositions=centers, physicsClientId=client,
                    )
                )
            if len(ids) != len(centers) or min(ids) < 0:
                raise RuntimeError(f"PyBullet created {len(ids)} of {len(centers)} {kind} boxes")
            out.extend(
                ObstacleBox(b, kind, int(i), c, half) for b, i, c in zip(cell_boxes, ids, centers, strict=True)
            )
        return out

    def _start_position(self) -> tuple[float, float]:
        """Centre [m] of the first free cell (row-major), or the map centre if none."""
        free = self._grid.free_cells()
        if len(free):
            x, y = self._grid.cell_to_world(free[0, 0], free[0, 1])
            return float(x), float(y)
        xmin, xmax, ymin, ymax = self._grid.extent
        return 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
