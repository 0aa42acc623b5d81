"""PyBullet world, robot and beam casting (gasbench.sim)."""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import tempfile
from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gasbench.errors import GasbenchError
from gasbench.grid import from_ascii
from gasbench.sim import World, merge_cells
from gasbench.sim.robot import HUSKY_URDF, MAX_RAYS_PER_BATCH, PAN_TILT_URDF, Robot, joint_infos

OUR_LINKS = ("mount_plate", "pan_link", "tilt_link", "tdlas_link")

# 12 x 8 cells of 0.5 m: a walled room with an internal wall segment and an unknown block.
ROOM = """
############
#..........#
#..........#
#...####...#
#..........#
#......??..#
#..........#
############
"""
CELL = 0.5


@contextlib.contextmanager
def captured_fd_output() -> Iterator[list[str]]:
    """Capture everything written to file descriptors 1 and 2 (C code included)."""
    libc = ctypes.CDLL(None)
    out: list[str] = []
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        saved = [os.dup(1), os.dup(2)]
        libc.fflush(None)
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            libc.fflush(None)
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            out.append(tmp.read().decode(errors="replace"))


@pytest.fixture(scope="module")
def room_grid():
    return from_ascii(ROOM, CELL)


@pytest.fixture(scope="module")
def world(room_grid):
    with World(room_grid) as w:
        yield w


@pytest.fixture()
def robot(world):
    r = world.robot
    r.set_pose(1.25, 1.25, 0.0)
    r.set_pan_tilt(0.0, 0.0)
    return r


# -- URDF --------------------------------------------------------------------------------

@pytest.mark.parametrize("key", ["husky_urdf", "pan_tilt_urdf"])
def test_a_missing_urdf_names_its_argument_and_path(tmp_path, key):
    client = p.connect(p.DIRECT)
    try:
        with pytest.raises(GasbenchError, match=rf"^{key}: file not found: .*none\.urdf$"):
            Robot(client, **{key: tmp_path / "none.urdf"})
    finally:
        p.disconnect(client)


def test_urdf_loads_without_warnings_and_has_named_revolute_joints():
    client = p.connect(p.DIRECT)
    try:
        with captured_fd_output() as ours:
            body = p.loadURDF(str(PAN_TILT_URDF), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                              physicsClientId=client)
        with captured_fd_output() as husky:
            p.loadURDF(str(HUSKY_URDF), physicsClientId=client)
        assert body >= 0
        # The capture works: the Husky's links without inertials are reported.
        assert "inertial" in husky[0].lower()
        text = ours[0].lower()
        assert "warning" not in text and "inertia" not in text, ours[0]
        assert not any(name in text for name in OUR_LINKS), ours[0]

        joints = joint_infos(body, client)
        assert joints["pan_joint"].type == p.JOINT_REVOLUTE
        assert joints["tilt_joint"].type == p.JOINT_REVOLUTE
        assert joints["pan_joint"].axis == pytest.approx((0.0, 0.0, 1.0))
        assert joints["tilt_joint"].axis == pytest.approx((0.0, 1.0, 0.0))
        assert joints["pan_joint"].lower_limit <= -math.pi + 1e-6 and joints["pan_joint"].upper_limit >= math.pi - 1e-6
        lo, hi = joints["tilt_joint"].lower_limit, joints["tilt_joint"].upper_limit
        assert lo < 0 < hi
        assert joints["tdlas_joint"].type == p.JOINT_FIXED
        assert joints["tdlas_joint"].link_name == "tdlas_link"
        for info in joints.values():
            mass, _, inertia = p.getDynamicsInfo(body, info.index, physicsClientId=client)[:3]
            assert mass > 0 and min(inertia) > 0, info.link_name
    finally:
        p.disconnect(physicsClientId=client)


def test_sensor_height_and_pose_follow_the_joints(robot):
    position, rot = robot.sensor_pose()
    assert position == pytest.approx([1.25, 1.25, 1.0], abs=1e-5)  # beam origin over the robot, 1.0 m up
    assert rot[:, 0] == pytest.approx([1.0, 0.0, 0.0], abs=1e-6)

    robot.set_pan_tilt(math.pi / 2, 0.0)
    position, rot = robot.sensor_pose()
    assert rot[:, 0] == pytest.approx([0.0, 1.0, 0.0], abs=1e-6)  # pan +90 deg: beam turns left
    assert position == pytest.approx([1.25, 1.25, 1.0], abs=1e-5)  # axes meet at the beam origin

    robot.set_pan_tilt(0.0, math.radians(30))  # positive tilt = down
    _, rot = robot.sensor_pose()
    assert rot[:, 0] == pytest.approx([math.cos(math.radians(30)), 0.0, -0.5], abs=1e-6)

    robot.set_pose(2.0, 3.0, math.pi / 2)
    robot.set_pan_tilt(math.pi / 2, 0.0)
    position, rot = robot.sensor_pose()
    assert rot[:, 0] == pytest.approx([-1.0, 0.0, 0.0], abs=1e-6)  # yaw and pan add up
    assert position == pytest.approx([2.0, 3.0, 1.0], abs=1e-5)


def test_set_pose_keeps_wheels_on_the_ground(world, robot):
    robot.set_pose(3.0, 2.0, 1.0)
    infos = joint_infos(robot.husky_id, world.client)
    wheel = infos["front_left_wheel"].index
    z = p.getLinkState(robot.husky_id, wheel, computeForwardKinematics=True, physicsClientId=world.client)[4][2]
    assert z == pytest.approx(0.17775, abs=1e-4)  # wheel radius
    assert robot.pose == pytest.approx((3.0, 2.0, 1.0))


def test_sensor_height_is_a_parameter(room_grid):
    with World(room_grid, sensor_height=1.6) as w:
        r = w.robot
        r.set_pose(2.0, 1.5, 0.7)
        assert r.sensor_pose().position == pytest.approx([2.0, 1.5, 1.6], abs=1e-5)
        # The mast stands on the Husky top plate and the mount plate sits on the mast.
        mast_lo, mast_hi = p.getAABB(r.mast_id, -1, physicsClientId=w.client)
        plate_lo, plate_hi = p.getAABB(r.pan_tilt_id, -1, physicsClientId=w.client)
        assert mast_lo[2] == pytest.approx(0.14493 + 0.224325, abs=1e-4)
        assert plate_lo[2] == pytest.approx(mast_hi[2], abs=1e-4)
        assert plate_hi[2] - plate_lo[2] == pytest.approx(0.012, abs=1e-4)
        assert np.add(plate_lo, plate_hi)[:2] / 2 == pytest.approx([2.0, 1.5], abs=1e-5)
        low = r.min_sensor_height
    with World(room_grid, sensor_height=low) as w:
        assert w.robot.mast_id is None
        assert w.robot.sensor_pose().position[2] == pytest.approx(low, abs=1e-5)
    with pytest.raises(GasbenchError, match="sensor height"), World(room_grid, sensor_height=0.3):
        pass


def test_tilt_outside_limits_is_rejected(robot):
    with pytest.raises(GasbenchError, match="tilt"):
        robot.set_pan_tilt(0.0, math.radians(80))
    with pytest.raises(GasbenchError, match="max range"):
        robot.sweep(0.0, 1.0, 0.1, max_range=0.3)  # ground tilt atan(1 / 0.3) = 73 deg


# -- merge_cells -------------------------------------------------------------------------

def paint(boxes, shape) -> np.ndarray:
    count = np.zeros(shape, dtype=int)
    for r0, c0, nr, nc in boxes:
        assert nr > 0 and nc > 0 and r0 >= 0 and c0 >= 0
        assert r0 + nr <= shape[0] and c0 + nc <= shape[1]
        count[r0 : r0 + nr, c0 : c0 + nc] += 1
    return count


@settings(max_examples=200, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(0, 25), st.integers(0, 25))))
def test_merge_cells_covers_exactly_without_overlap(mask):
    boxes = merge_cells(mask)
    count = paint(boxes, mask.shape)
    assert np.array_equal(count, mask.astype(int))  # every true cell once, nothing else
    assert len(boxes) <= int(mask.sum())


def test_merge_cells_merges_walls():
    mask = from_ascii(ROOM, CELL).occupied
    boxes = merge_cells(mask)
    assert np.array_equal(paint(boxes, mask.shape), mask.astype(int))
    # bottom wall, top wall, the two side walls between them, the internal wall
    assert len(boxes) == 5 < int(mask.sum())
    assert merge_cells(np.ones((4, 7), bool)) == [(0, 0, 4, 7)]
    assert merge_cells(np.zeros((3, 3), bool)) == []
    with pytest.raises(GasbenchError):
        merge_cells(np.ones(5, bool))


def test_world_boxes_match_grid(world, room_grid):
    occupied = paint([b.cells for b in world.boxes if b.kind == "occupied"], room_grid.shape)
    unknown = paint([b.cells for b in world.boxes if b.kind == "unknown"], room_grid.shape)
    assert np.array_equal(occupied, room_grid.occupied.astype(int))
    assert np.array_equal(unknown, room_grid.unknown.astype(int))
    assert len(set(world.obstacle_ids)) == len(world.boxes)
    for box in world.boxes:
        (lo, hi) = p.getAABB(box.body_id, physicsClientId=world.client)
        x0, y0 = room_grid.origin[0] + box.cells.col0 * CELL, room_grid.origin[1] + box.cells.row0 * CELL
        assert lo[0] == pytest.approx(x0, abs=0.02) and lo[1] == pytest.approx(y0, abs=0.02)
        assert hi[0] == pytest.approx(x0 + box.cells.cols * CELL, abs=0.02)
        assert hi[2] == pytest.approx(world.obstacle_height, abs=0.02)


def test_unknown_cells_can_be_free(room_grid):
    with World(room_grid, unknown_is_obstacle=False) as w:
        assert {b.kind for b in w.boxes} == {"occupied"}
        assert len(w.obstacle_ids) == len(merge_cells(room_grid.occupied))


# -- beams -------------------------------------------------------------------------------

def test_beam_stops_at_wall(world, room_grid, robot):
    x, y = room_grid.cell_to_world(1, 2)  # free row 1: nothing between the robot and the east wall
    robot.set_pose(float(x), float(y), 0.0)
    sweep = robot.sweep(center=0.0, fov=0.0, step=0.01, max_range=10.0)
    wall_x = room_grid.origin[0] + 11 * CELL  # west face of the east wall (column 11)
    expected = (wall_x - float(x)) / math.cos(sweep.tilt)
    assert sweep.hit_body[0] in world.obstacle_ids
    assert not sweep.hit_ground[0]
    assert sweep.length[0] == pytest.approx(expected, abs=0.03)
    assert sweep.end[0, 0] == pytest.approx(wall_x, abs=0.03)

    # Facing north from below the internal wall (rows 4, cols 4..7): its south face.
    x, y = room_grid.cell_to_world(2, 5)
    robot.set_pose(float(x), float(y), math.pi / 2)
    sweep = robot.sweep(center=0.0, fov=0.0, step=0.01, max_range=10.0, tilt=0.0)
    face_y = room_grid.origin[1] + 4 * CELL
    assert sweep.length[0] == pytest.approx(face_y - float(y), abs=0.03)
    assert sweep.end[0, 2] == pytest.approx(1.0, abs=1e-4)


def test_ground_tilt_reaches_ground_at_max_range():
    open_field = from_ascii("\n".join(["." * 40] * 40), 1.0)
    with World(open_field) as w:
        w.robot.set_pose(20.0, 20.0, 0.3)
        for max_range in (3.0, 8.0, 15.0):
            sweep = w.robot.sweep(center=0.0, fov=2 * math.pi, step=math.radians(10), max_range=max_range)
            assert sweep.tilt == pytest.approx(math.atan(1.0 / max_range))
            assert sweep.hit_ground.all()
            assert (sweep.hit_body == w.ground_id).all()
            horizontal = np.hypot(*(sweep.end - sweep.origin)[:, :2].T)
            assert horizontal == pytest.approx(max_range, abs=0.01)
            assert sweep.end[:, 2] == pytest.approx(0.0, abs=1e-3)
        # Level beams never meet the ground: they end at the range limit.
        sweep = w.robot.sweep(center=0.0, fov=math.pi, step=math.radians(5), max_range=5.0, tilt=0.0)
        assert (sweep.hit_body == -1).all() and not sweep.hit_ground.any()
        assert sweep.length == pytest.approx(5.0)


def test_aimed_beams_meet_walls_at_the_aim_height_and_the_floor_elsewhere():
    # a wall 3 m east of the robot, open floor to the north
    field = from_ascii("\n".join(["." * 20] * 10 + ["." * 13 + "#" + "." * 6] * 10), 1.0)
    with World(field) as w:
        w.robot.set_pose(10.5, 5.5, 0.0)
        sweep = w.robot.sweep(center=math.pi / 4, fov=math.pi / 2, step=math.radians(1), max_range=8.0,
                              aim_height=0.5)
        plain = w.robot.sweep(center=math.pi / 4, fov=math.pi / 2, step=math.radians(1), max_range=8.0)
        on_wall = np.isin(sweep.hit_body, w.obstacle_ids)
        assert on_wall.sum() >= 10 and (~on_wall).sum() >= 10
        assert sweep.end[on_wall, 2] == pytest.approx(0.5, abs=0.01)  # at the pipes
        assert sweep.end[on_wall, 0] == pytest.approx(13.0, abs=0.01)  # on the wall's west face
        reach = np.hypot(*(sweep.end - sweep.origin)[on_wall, :2].T)
        assert sweep.tilts[on_wall] == pytest.approx(np.arctan2(sweep.origin[on_wall, 2] - 0.5, reach), abs=1e-3)
        # beams with no wall in range keep the ground tilt and meet the floor at the range
        assert sweep.hit_ground[~on_wall].all() and (sweep.tilts[~on_wall] == sweep.tilt).all()
        np.testing.assert_array_equal(sweep.end[~on_wall], plain.end[~on_wall])
        # without aiming, the beams meet the wall anywhere from 0.37 to 0.69 m up, as their reach varies
        assert np.ptp(plain.end[on_wall, 2]) > 0.25
    with pytest.raises(GasbenchError, match="aim height"):
        w2 = World(field)
        with w2:
            w2.robot.sweep(center=0.0, fov=0.0, step=0.1, max_range=5.0, aim_height=-1.0)


def test_a_beam_aimed_steeper_than_the_tilt_limit_stays_at_the_limit():
    # 0.25 m from the wall, the 0.5 m aim height is 63.4° down; the pan-tilt unit stops at its limit
    field = from_ascii("\n".join(["." * 20] * 10 + ["." * 13 + "#" + "." * 6] * 10), 1.0)
    with World(field) as w:
        w.robot.set_pose(10.5, 5.5, 0.0)
        ox = w.robot.sweep(center=0.0, fov=0.0, step=0.1, max_range=8.0).origin[0, 0]
        w.robot.set_pose(10.5 + (12.75 - ox), 5.5, 0.0)
        sweep = w.robot.sweep(center=0.0, fov=0.0, step=0.1, max_range=8.0, aim_height=0.5)
        limit = w.robot.tilt_limits[1]
        assert sweep.origin[0, 0] == pytest.approx(12.75, abs=1e-6)
        assert math.atan2(sweep.origin[0, 2] - 0.5, 0.25) > limit
        assert sweep.tilts[0] == pytest.approx(limit)
        assert sweep.end[0, 0] == pytest.approx(13.0, abs=0.01)
        assert sweep.end[0, 2] == pytest.approx(sweep.origin[0, 2] - 0.25 * math.tan(limit), abs=0.01)


def test_beams_never_hit_the_robot(world, robot):
    robot.set_pose(1.25, 1.25, 0.3)  # >= 0.75 m from every obstacle
    _, hi = robot.tilt_limits
    sweep = robot.sweep(center=0.0, fov=2 * math.pi, step=math.radians(5), max_range=0.6, tilt=hi)
    assert not np.isin(sweep.hit_body, robot.body_ids).any()
    assert sweep.hit_ground.all()  # steeply down: straight through the Husky onto the floor
    # Without the robot filter the same beams hit the Husky (so the test above means something).
    raw = p.rayTestBatch(sweep.origin.tolist(), sweep.end.tolist(), physicsClientId=world.client)
    assert sum(r[0] in robot.body_ids for r in raw) > len(raw) // 3


def _ray_batches(monkeypatch) -> list[int]:
    """The size of each ``rayTestBatch`` call from now on, in call order."""
    calls: list[int] = []
    original = p.rayTestBatch

    def counting(*args, **kwargs):
        calls.append(len(args[0]))
        return original(*args, **kwargs)

    monkeypatch.setattr(p, "rayTestBatch", counting)
    return calls


def test_sweep_90_deg_at_1_deg_is_91_beams_in_one_batch(world, robot, monkeypatch):
    calls = _ray_batches(monkeypatch)
    robot.set_pose(2.0, 1.25, 0.4)
    before = (robot.pan, robot.tilt)
    sweep = robot.sweep(center=math.radians(20), fov=math.radians(90), step=math.radians(1), max_range=4.0)
    assert calls == [91]
    assert sweep.n_beams == 91
    for field in ("origin", "direction", "end"):
        assert getattr(sweep, field).shape == (91, 3)
    assert sweep.pan[0] == pytest.approx(math.radians(-25)) and sweep.pan[-1] == pytest.approx(math.radians(65))
    assert np.diff(sweep.pan) == pytest.approx(math.radians(1))
    assert np.linalg.norm(sweep.direction, axis=1) == pytest.approx(1.0)
    # Beam azimuths are yaw + pan; the joints are restored afterwards.
    azimuth = np.arctan2(sweep.direction[:, 1], sweep.direction[:, 0])
    assert azimuth == pytest.approx(0.4 + sweep.pan, abs=1e-5)
    assert (robot.pan, robot.tilt) == pytest.approx(before)
    assert np.allclose(sweep.end, sweep.origin + sweep.direction * sweep.length[:, None], atol=1e-6)


def test_an_aimed_sweep_casts_one_probe_batch_then_one_beam_batch(world, robot, monkeypatch):
    """As gasbench.sim.execute's docstring and README's *Simulation* say."""
    calls = _ray_batches(monkeypatch)
    robot.set_pose(2.0, 1.25, 0.4)
    robot.sweep(center=0.0, fov=math.radians(90), step=math.radians(1), max_range=4.0, aim_height=0.5)
    assert calls == [91, 91]


def test_a_full_turn_sweep_casts_each_direction_once(world, robot):
    robot.set_pose(2.0, 1.25, 0.0)
    sweep = robot.sweep(center=0.0, fov=2 * math.pi, step=math.radians(1), max_range=4.0)
    assert sweep.n_beams == 360
    azimuth = np.round(np.degrees(np.arctan2(sweep.direction[:, 1], sweep.direction[:, 0]))) % 360
    assert len(set(azimuth.tolist())) == 360


@pytest.mark.parametrize(("step_deg", "beams"), [(4.0, 24), (7.0, 14), (100.0, 2), (90.0, 2)])
def test_a_sweep_spans_its_whole_sector_whatever_the_step(world, robot, step_deg: float, beams: int):
    # 90 deg is not a multiple of 4 or 7 deg: the steps shrink to cover the sector evenly,
    # so no slice at one edge goes unscanned and the pattern is centred on the heading
    robot.set_pose(2.0, 1.25, 0.0)
    sweep = robot.sweep(center=math.radians(10), fov=math.radians(90), step=math.radians(step_deg), max_range=4.0)
    assert sweep.n_beams == beams
    assert sweep.pan[0] == pytest.approx(math.radians(-35)) and sweep.pan[-1] == pytest.approx(math.radians(55))
    assert np.diff(sweep.pan) == pytest.approx(math.radians(90 / (beams - 1)))
    assert np.diff(sweep.pan).max() <= math.radians(step_deg) + 1e-12


def test_large_sweeps_are_split_into_batches(world, robot, monkeypatch):
    calls = _ray_batches(monkeypatch)
    n = MAX_RAYS_PER_BATCH + 1
    sweep = robot.sweep(center=0.0, fov=math.pi, step=math.pi / (n - 1), max_range=3.0)
    assert sweep.n_beams == n
    assert calls == [MAX_RAYS_PER_BATCH, 1]
    assert max(calls) <= 16384
    assert (sweep.hit_body != -1).all()  # every beam got a result


def test_bad_sweep_arguments(robot):
    for kwargs in ({"step": 0.0}, {"fov": -1.0}, {"fov": 7.0}, {"max_range": 0.0}, {"max_range": math.nan}):
        args = {"center": 0.0, "fov": 1.0, "step": 0.1, "max_range": 5.0} | kwargs
        with pytest.raises(GasbenchError):
            robot.sweep(**args)


# -- world lifetime ----------------------------------------------------------------------

def test_world_is_a_context_manager_and_disconnects(room_grid, tmp_path):
    world = World(room_grid)
    with pytest.raises(RuntimeError):
        _ = world.client
    with world as w:
        client = w.client
        assert p.isConnected(physicsClientId=client)
        assert w.ground_id >= 0 and len(w.obstacle_ids) > 0
        png = w.snapshot(tmp_path / "top.png", width=160, height=120)
        w.snapshot(tmp_path / "oblique.png", width=160, height=120, view="oblique")
        with pytest.raises(GasbenchError, match="view"):
            w.snapshot(tmp_path / "x.png", view="side")
    assert not p.isConnected(physicsClientId=client)
    assert not world.is_connected
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    with pytest.raises(ZeroDivisionError), World(room_grid) as w:
        client = w.client
        _ = 1 / 0
    assert not p.isConnected(physicsClientId=client)


def test_bad_world_arguments(room_grid):
    with pytest.raises(GasbenchError, match="obstacle height"):
        World(room_grid, obstacle_height=0.0)
    with pytest.raises(GasbenchError, match="OccupancyGrid"):
        World(np.zeros((3, 3), bool))  # type: ignore[arg-type]


def test_the_scenarios_lowest_sensor_height_is_the_robots(room_grid):
    """Scenario validation refuses sensor heights below LOWEST_SENSOR_HEIGHT_M without
    PyBullet; it must be the robot's lowest beam origin, rounded up to the mm."""
    from gasbench.scenario import LOWEST_SENSOR_HEIGHT_M

    with World(room_grid, sensor_height=1.0) as w:
        low = w.robot.min_sensor_height
    assert low <= LOWEST_SENSOR_HEIGHT_M < low + 1e-3


def test_oblique_snapshot_frames_the_map_and_shows_the_robot(tmp_path):
    # the indoor map, 61.5 m x 20 m: the robot (a Husky, about 1 m long) in its corridor
    from PIL import Image

    from gasbench.scenario import load_scenario

    sc = load_scenario("indoor")
    grid = sc.load_grid()
    start = np.array([1.75, 10.25])
    far = np.array(grid.cell_to_world(*grid.free_cells()[-1]), dtype=float)
    with World(grid, obstacle_height=sc.map.obstacle_height_m, sensor_height=sc.sensing.sensor_height_m) as w:
        cam = w.camera("oblique", 1024, None)
        xmin, xmax, ymin, ymax = grid.extent
        corners = cam.pixel(np.array([(x, y, z) for x in (xmin, xmax) for y in (ymin, ymax)
                                      for z in (0.0, sc.map.obstacle_height_m)]))
        # tight: the map's box is inside the frame, spans its width to the 2 % border, and
        # the fitted height leaves the same border above and below
        assert (corners >= 0).all() and (corners[:, 0] <= cam.width).all() and (corners[:, 1] <= cam.height).all()
        border = 0.5 * (cam.width - np.ptp(corners[:, 0]))
        assert border <= 0.02 * cam.width and 0.5 * (cam.height - np.ptp(corners[:, 1])) == pytest.approx(border, abs=2)
        images = {}
        for name, (x, y) in (("start", start), ("far", far)):
            w.robot.set_pose(float(x), float(y), 0.0)
            path = w.snapshot(tmp_path / f"{name}.png", 1024, None, view="oblique", mark_robot=False)
            images[name] = np.asarray(Image.open(path), dtype=int)
        w.robot.set_pose(*start, 0.0)
        marked = np.asarray(Image.open(w.snapshot(tmp_path / "marked.png", 1024, None, view="oblique")), dtype=int)
    assert images["start"].shape == (cam.height, cam.width, 3)
    col, row = cam.pixel(np.array([[*start, 0.5]]))[0]
    rr, cc = np.mgrid[:cam.height, :cam.width]
    near = np.hypot(rr - row, cc - col) < 25
    robot_pixels = (np.abs(images["start"] - images["far"]).sum(axis=2) > 30) & near
    assert robot_pixels.sum() >= 80, robot_pixels.sum()  # the robot is seen where it stands
    red = (marked[..., 0] > 180) & (marked[..., 1] < 60) & (marked[..., 2] < 60)
    assert red[near].sum() >= 50 and red[~near].sum() == 0  # the ring is round it, nowhere else
