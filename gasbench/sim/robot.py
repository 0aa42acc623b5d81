"""Kinematic Husky + pan-tilt TDLAS robot and its laser beam casting.

The robot is a *kinematic rig*: the Clearpath Husky (``pybullet_data/husky``), an
aluminium mast on its top plate and the pan-tilt unit ``urdf/tdlas_pan_tilt.urdf`` are
three fixed-base bodies that :meth:`Robot.set_pose` teleports together.  Nothing is
simulated dynamically and the simulation is never stepped; plan following means
"teleport to the next measurement pose, sweep the beam".

Conventions
-----------
* World frame: ROS map frame, z up, ground at z = 0.
* Robot pose (x, y, yaw) [m, m, rad]: the Husky's ``base_footprint`` (on the ground,
  under the chassis centre), yaw counter-clockwise from +x.
* Pan [rad]: counter-clockwise seen from above, relative to the robot heading.
* Tilt [rad]: ROS pitch convention, **positive pitches the beam down** towards the
  ground, negative up; joint limits -30 deg .. +60 deg.
* The pan and tilt axes intersect at the beam origin, the origin of ``tdlas_link``,
  whose +x axis is the beam.  The beam origin is therefore a fixed point on the robot,
  ``sensor_height`` [m] above the ground over ``mount_xy`` of the base frame; the mast
  length is chosen to put it there.
* ``max_range`` [m] of a sweep is the *horizontal* (map-plane) reach of the beam, the
  range of the 2-D sensing model.  A beam tilted by ``t`` is cast over the slant length
  ``max_range / cos(t)``; with the default ground-grazing tilt
  ``atan(sensor_height / max_range)`` it meets the ground exactly at ``max_range``.

Robot bodies are put in their own collision filter group and every ray is cast with a
mask that excludes that group, so a beam never hits the robot itself, whatever the tilt.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pybullet as p
import pybullet_data

from gasbench.errors import GasbenchError, file_not_found, require_finite
from gasbench.resources import PAN_TILT_URDF

__all__ = [
    "HUSKY_URDF",
    "MAX_RAYS_PER_BATCH",
    "PAN_TILT_URDF",
    "RAY_COLLISION_MASK",
    "ROBOT_COLLISION_GROUP",
    "JointInfo",
    "LinkState",
    "Pose2D",
    "RayHits",
    "Robot",
    "SensorPose",
    "Sweep",
    "cast_rays",
    "joint_infos",
]

#: Clearpath Husky shipped with pybullet_data.
HUSKY_URDF = Path(pybullet_data.getDataPath()) / "husky" / "husky.urdf"

#: Height [m] of the Husky top plate's upper face above its ``top_plate_link`` frame
#: (maximum z of ``husky/meshes/top_plate.stl``).
TOP_PLATE_SURFACE_Z = 0.224325
#: Mast radius [m]; the mast is a static (massless) cylinder.
MAST_RADIUS = 0.02
#: Masts shorter than this [m] are not built (the pan-tilt sits on the top plate).
MIN_MAST_LENGTH = 1e-3

#: Collision filter group of every robot body; rays never hit this group.
ROBOT_COLLISION_GROUP = 1 << 6
#: Collision filter mask used for all beams: every group except the robot's.
RAY_COLLISION_MASK = 0xFFFF & ~ROBOT_COLLISION_GROUP
#: Rays per ``rayTestBatch`` call.  PyBullet 3.2.7 refuses more than 16384 rays and,
#: with exactly 16384, silently returns only 16383 results; 16383 is the safe maximum.
MAX_RAYS_PER_BATCH = 16383
#: Extra cast length [m] so that a beam aimed exactly at the ground at ``max_range``
#: reports the ground hit instead of ending on it.
RANGE_SLACK = 1e-3
#: Upper bound on beams per sweep (memory guard against absurd ``fov / step``).
MAX_BEAMS_PER_SWEEP = 1_000_000

_PAN_JOINT, _TILT_JOINT, _SENSOR_LINK = "pan_joint", "tilt_joint", "tdlas_link"
_TOP_PLATE_LINK = "top_plate_link"
_MAST_RGBA = (0.6, 0.6, 0.62, 1.0)


# -- PyBullet record types --------------------------------------------------------------

class JointInfo(NamedTuple):
    """``getJointInfo`` with names decoded.  Frames are relative to the parent's COM."""

    index: int
    name: str
    type: int  # p.JOINT_REVOLUTE, p.JOINT_PRISMATIC, p.JOINT_FIXED, ...
    q_index: int
    u_index: int
    flags: int
    damping: float
    friction: float
    lower_limit: float  # [rad] or [m]
    upper_limit: float  # [rad] or [m]
    max_force: float  # [N m] or [N]
    max_velocity: float  # [rad/s] or [m/s]
    link_name: str  # child link; its link index equals ``index``
    axis: tuple[float, float, float]  # in the child link frame
    parent_frame_position: tuple[float, float, float]  # [m]
    parent_frame_orientation: tuple[float, float, float, float]  # quaternion (x, y, z, w)
    parent_index: int  # -1 = base

    @classmethod
    def from_pybullet(cls, raw: Sequence) -> JointInfo:
        fields = list(raw)
        fields[1] = fields[1].decode()
        fields[12] = fields[12].decode()
        return cls(*fields)


class LinkState(NamedTuple):
    """``getLinkState(..., computeForwardKinematics=True)``: COM and URDF link frames."""

    com_position: tuple[float, float, float]  # [m], world
    com_orientation: tuple[float, float, float, float]
    local_inertial_position: tuple[float, float, float]  # [m], COM in the link frame
    local_inertial_orientation: tuple[float, float, float, float]
    frame_position: tuple[float, float, float]  # [m], URDF link frame in the world
    frame_orientation: tuple[float, float, float, float]

    @classmethod
    def from_pybullet(cls, raw: Sequence) -> LinkState:
        return cls(*raw[:6])


class Pose2D(NamedTuple):
    """Planar robot pose: ``x`` [m], ``y`` [m], ``yaw`` [rad]."""

    x: float
    y: float
    yaw: float


class SensorPose(NamedTuple):
    """Beam origin ``position`` (3,) [m] and ``rotation`` (3, 3) world-from-sensor.

    ``rotation[:, 0]`` is the beam direction (unit).
    """

    position: np.ndarray
    rotation: np.ndarray


class RayHits(NamedTuple):
    """Result of :func:`cast_rays` for n rays (``-1`` / NaN where nothing was hit)."""

    body: np.ndarray  # (n,) int, body unique id or -1
    link: np.ndarray  # (n,) int, link index (-1 = base)
    fraction: np.ndarray  # (n,) float in [0, 1]; 1 where nothing was hit
    position: np.ndarray  # (n, 3) [m]; the ray end where nothing was hit
    normal: np.ndarray  # (n, 3) unit surface normal; NaN where nothing was hit
    n_batches: int  # rayTestBatch calls made


class Sweep(NamedTuple):
    """One pan sweep of the beam: n beams at fixed tilt.

    Attributes:
        pan: (n,) pan angle [rad] relative to the robot heading, as requested
            (not wrapped into the joint range).
        origin: (n, 3) beam origin [m].
        direction: (n, 3) unit beam direction.
        end: (n, 3) where the beam ends [m]: first hit or the range limit.
        length: (n,) slant length [m] of the beam from origin to end.
        hit_body: (n,) int body id hit, -1 if nothing within range.
        hit_ground: (n,) bool, the beam ended on the ground.
        tilt: tilt angle [rad] of the sweep (positive = down); with ``aim_height``, the
            tilt of the beams that meet no surface within range.
        max_range: horizontal reach [m] the beams were cast to.
        tilts: (n,) tilt [rad] of each beam (all ``tilt`` unless aimed).
    """

    pan: np.ndarray
    origin: np.ndarray
    direction: np.ndarray
    end: np.ndarray
    length: np.ndarray
    hit_body: np.ndarray
    hit_ground: np.ndarray
    tilt: float
    max_range: float
    tilts: np.ndarray | None = None

    @property
    def n_beams(self) -> int:
        """Number of beams."""
        return int(self.pan.shape[0])


# -- helpers ------------------------------------------------------------------------------

def joint_infos(body: int, client: int) -> dict[str, JointInfo]:
    """All joints of ``body`` by name."""
    n = p.getNumJoints(body, physicsClientId=client)
    infos = (JointInfo.from_pybullet(p.getJointInfo(body, j, physicsClientId=client)) for j in range(n))
    return {info.name: info for info in infos}


def _link_index(infos: dict[str, JointInfo], link_name: str, body_name: str) -> int:
    for info in infos.values():
        if info.link_name == link_name:
            return info.index
    names = sorted(info.link_name for info in infos.values())
    raise GasbenchError(f"{body_name} has no link '{link_name}'; links: {names}")


def _rotation(quaternion: Sequence[float], client: int) -> np.ndarray:
    return np.asarray(p.getMatrixFromQuaternion(quaternion, physicsClientId=client), dtype=float).reshape(3, 3)


def _x_axes(quaternions: np.ndarray) -> np.ndarray:
    """(n, 3) unit x axes of the frames with (n, 4) quaternions (x, y, z, w)."""
    q = quaternions / np.linalg.norm(quaternions, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.column_stack((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)))


def _wrap(angle: float) -> float:
    """Angle in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _load_urdf(path: Path, client: int, key: str, flags: int = 0) -> int:
    """Load the URDF ``path`` as a fixed-base body; ``key``: the argument that named it."""
    if not path.is_file():
        raise file_not_found(path, key)
    from gasbench.quiet import quiet_c_output

    with quiet_c_output():  # the stock Husky warns about links without inertia
        body = p.loadURDF(str(path), useFixedBase=True, flags=flags, physicsClientId=client)
    if body < 0:
        raise GasbenchError(f"PyBullet could not load {path}")
    return body


def cast_rays(
    client: int,
    origins: np.ndarray,
    ends: np.ndarray,
    collision_filter_mask: int = RAY_COLLISION_MASK,
    num_threads: int = 1,
) -> RayHits:
    """Cast rays ``origins[i] -> ends[i]`` (both (n, 3) [m]) and report the first hits.

    Uses one ``rayTestBatch`` call per :data:`MAX_RAYS_PER_BATCH` rays.  The default
    mask skips the robot's bodies.  ``num_threads`` as in ``rayTestBatch`` (1 = calling
    thread only, 0 = let Bullet decide).
    """
    origins = np.asarray(origins, dtype=float).reshape(-1, 3)
    ends = np.asarray(ends, dtype=float).reshape(-1, 3)
    if origins.shape != ends.shape:
        raise GasbenchError(f"ray origins {origins.shape} and ends {ends.shape} differ in shape")
    n = origins.shape[0]
    body = np.full(n, -1, dtype=int)
    link = np.full(n, -1, dtype=int)
    fraction = np.ones(n)
    position = ends.copy()
    normal = np.full((n, 3), np.nan)
    n_batches = 0
    for lo in range(0, n, MAX_RAYS_PER_BATCH):
        hi = min(lo + MAX_RAYS_PER_BATCH, n)
        results = p.rayTestBatch(
            origins[lo:hi].tolist(),
            ends[lo:hi].tolist(),
            numThreads=num_threads,
            collisionFilterMask=collision_filter_mask,
            physicsClientId=client,
        )
        n_batches += 1
        if len(results) != hi - lo:
            raise RuntimeError(f"rayTestBatch returned {len(results)} results for {hi - lo} rays")
        uid = np.fromiter((r[0] for r in results), dtype=int, count=hi - lo)
        hit = np.flatnonzero(uid >= 0)
        if hit.size:
            sel = [results[i] for i in hit.tolist()]
            rows = hit + lo
            body[rows] = uid[hit]
            link[rows] = [r[1] for r in sel]
            fraction[rows] = [r[2] for r in sel]
            position[rows] = [r[3] for r in sel]
            normal[rows] = [r[4] for r in sel]
    return RayHits(body, link, fraction, position, normal, n_batches)


# -- the robot ----------------------------------------------------------------------------

class Robot:
    """Husky with a mast and a pan-tilt TDLAS head, moved kinematically.

    Normally created by :class:`gasbench.sim.world.World`.

    Args:
        client: PyBullet physics client id.
        sensor_height: height [m] of the beam origin above the ground; at least
            :attr:`min_sensor_height` (pan-tilt directly on the top plate).
        ground_id: body id of the ground, used to flag ground hits (-1: none).
        mount_xy: (x, y) [m] of the pan axis in the Husky base frame (default: the
            chassis centre, so the beam origin is above the robot pose).
        pan_tilt_urdf: pan-tilt model to load.
        husky_urdf: Husky model to load.
    """

    def __init__(
        self,
        client: int,
        sensor_height: float = 1.0,
        ground_id: int = -1,
        mount_xy: tuple[float, float] = (0.0, 0.0),
        pan_tilt_urdf: Path = PAN_TILT_URDF,
        husky_urdf: Path = HUSKY_URDF,
    ) -> None:
        self._client = int(client)
        self._ground_id = int(ground_id)
        sensor_height = require_finite("sensor height [m]", sensor_height)
        mx, my = (require_finite("mount x [m]", mount_xy[0]), require_finite("mount y [m]", mount_xy[1]))

        self._husky = _load_urdf(Path(husky_urdf), self._client, "husky_urdf")
        self._pan_tilt = _load_urdf(Path(pan_tilt_urdf), self._client, "pan_tilt_urdf",
                                    flags=p.URDF_USE_INERTIA_FROM_FILE)
        # Base pose in PyBullet is that of the base COM; keep the COM offsets to place
        # the URDF base frames instead.
        self._base_inertial = {
            body: tuple(p.getDynamicsInfo(body, -1, physicsClientId=self._client)[3:5])
            for body in (self._husky, self._pan_tilt)
        }
        self._joints = self._pan_tilt_joints(pan_tilt_urdf)
        self._pan_index = self._joints[_PAN_JOINT].index
        self._tilt_index = self._joints[_TILT_JOINT].index
        self._sensor_link = _link_index(self._joints, _SENSOR_LINK, str(pan_tilt_urdf))

        plate_z, beam_above_mount = self._rig_heights(husky_urdf)
        self._min_sensor_height = plate_z + beam_above_mount
        mast_length = self._mast_length(sensor_height)
        self._sensor_height = sensor_height
        self._mount_in_base = np.array([mx, my, plate_z + mast_length])  # mount plate bottom
        self._mast_in_base = np.array([mx, my, plate_z + 0.5 * mast_length])
        self._mast = self._build_mast(mast_length)
        self._body_ids = tuple(b for b in (self._husky, self._mast, self._pan_tilt) if b is not None)
        self._hide_from_beams()

        self._pose = Pose2D(0.0, 0.0, 0.0)
        self.set_pan_tilt(0.0, 0.0)
        self.set_pose(0.0, 0.0, 0.0)

    # -- building the rig --------------------------------------------------------------
    def _pan_tilt_joints(self, pan_tilt_urdf: Path) -> dict[str, JointInfo]:
        """The pan-tilt's joints by name, checked to have revolute pan and tilt joints."""
        joints = joint_infos(self._pan_tilt, self._client)
        for name in (_PAN_JOINT, _TILT_JOINT):
            if name not in joints:
                raise GasbenchError(f"{pan_tilt_urdf} has no joint '{name}'; joints: {sorted(joints)}")
            if joints[name].type != p.JOINT_REVOLUTE:
                raise GasbenchError(f"{pan_tilt_urdf}: joint '{name}' must be revolute")
        return joints

    def _rig_heights(self, husky_urdf: Path) -> tuple[float, float]:
        """Heights [m] read from the models at the identity pose: the top plate surface in
        the Husky base frame, and the beam origin above the pan-tilt's mount plate bottom face."""
        self._reset_base_frame(self._husky, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        self._reset_base_frame(self._pan_tilt, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        top_plate = _link_index(joint_infos(self._husky, self._client), _TOP_PLATE_LINK, str(husky_urdf))
        plate_z = self._link_state(self._husky, top_plate).frame_position[2] + TOP_PLATE_SURFACE_Z
        beam_above_mount = self._link_state(self._pan_tilt, self._sensor_link).frame_position[2]
        return plate_z, beam_above_mount

    def _mast_length(self, sensor_height: float) -> float:
        """Mast length [m] that puts the beam origin at ``sensor_height`` [m]; a height below
        :attr:`min_sensor_height` (more than rounding) is a :class:`GasbenchError`."""
        mast_length = sensor_height - self._min_sensor_height
        if mast_length < -1e-9:
            raise GasbenchError(
                f"sensor height {sensor_height} m is below the lowest possible beam origin "
                f"{self._min_sensor_height:.3f} m (pan-tilt directly on the Husky top plate); "
                f"use a sensor height >= {self._min_sensor_height:.3f} m"
            )
        return max(mast_length, 0.0)

    def _build_mast(self, mast_length: float) -> int | None:
        """A static cylinder of ``mast_length`` [m] (its base frame at its centre); ``None``
        when it is shorter than :data:`MIN_MAST_LENGTH`."""
        if mast_length < MIN_MAST_LENGTH:
            return None
        col = p.createCollisionShape(
            p.GEOM_CYLINDER, radius=MAST_RADIUS, height=mast_length, physicsClientId=self._client
        )
        vis = p.createVisualShape(
            p.GEOM_CYLINDER, radius=MAST_RADIUS, length=mast_length, rgbaColor=_MAST_RGBA,
            physicsClientId=self._client,
        )
        mast = p.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
            physicsClientId=self._client,
        )
        self._base_inertial[mast] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        return mast

    def _hide_from_beams(self) -> None:
        """Put every robot body in its own collision group, so that beams (cast with
        RAY_COLLISION_MASK) skip the robot and robot parts never collide with each other."""
        for body in self._body_ids:
            for link in range(-1, p.getNumJoints(body, physicsClientId=self._client)):
                p.setCollisionFilterGroupMask(
                    body, link, ROBOT_COLLISION_GROUP, RAY_COLLISION_MASK, physicsClientId=self._client
                )

    # -- properties --------------------------------------------------------------------
    @property
    def client(self) -> int:
        """PyBullet physics client id."""
        return self._client

    @property
    def husky_id(self) -> int:
        return self._husky

    @property
    def pan_tilt_id(self) -> int:
        return self._pan_tilt

    @property
    def mast_id(self) -> int | None:
        """Mast body id, ``None`` when the pan-tilt sits directly on the top plate."""
        return self._mast

    @property
    def body_ids(self) -> tuple[int, ...]:
        """All robot bodies (Husky, mast, pan-tilt); beams never hit these."""
        return self._body_ids

    @property
    def sensor_height(self) -> float:
        """Beam origin height [m] above the ground."""
        return self._sensor_height

    @property
    def min_sensor_height(self) -> float:
        """Lowest possible beam origin height [m] (no mast)."""
        return self._min_sensor_height

    @property
    def pose(self) -> Pose2D:
        """Current (x [m], y [m], yaw [rad]) of the Husky base."""
        return self._pose

    @property
    def pan_limits(self) -> tuple[float, float]:
        """(lower, upper) [rad] of the pan joint."""
        info = self._joints[_PAN_JOINT]
        return info.lower_limit, info.upper_limit

    @property
    def tilt_limits(self) -> tuple[float, float]:
        """(lower, upper) [rad] of the tilt joint (positive = down)."""
        info = self._joints[_TILT_JOINT]
        return info.lower_limit, info.upper_limit

    @property
    def pan(self) -> float:
        """Pan joint angle [rad]."""
        return p.getJointState(self._pan_tilt, self._pan_index, physicsClientId=self._client)[0]

    @property
    def tilt(self) -> float:
        """Tilt joint angle [rad] (positive = down)."""
        return p.getJointState(self._pan_tilt, self._tilt_index, physicsClientId=self._client)[0]

    # -- motion ------------------------------------------------------------------------
    def set_pose(self, x: float, y: float, yaw: float) -> None:
        """Teleport the robot to (x [m], y [m], yaw [rad]); wheels on the ground.

        Mast and pan-tilt move with it; joint angles are kept.
        """
        x, y, yaw = require_finite("x [m]", x), require_finite("y [m]", y), require_finite("yaw [rad]", yaw)
        orn = p.getQuaternionFromEuler((0.0, 0.0, yaw), physicsClientId=self._client)
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        base = np.array([x, y, 0.0])
        self._reset_base_frame(self._husky, base, orn)
        if self._mast is not None:
            self._reset_base_frame(self._mast, base + rot @ self._mast_in_base, orn)
        self._reset_base_frame(self._pan_tilt, base + rot @ self._mount_in_base, orn)
        self._pose = Pose2D(x, y, yaw)

    def set_pan_tilt(self, pan: float, tilt: float) -> None:
        """Set the pan [rad] (wrapped into the joint range) and tilt [rad] (within limits).

        Pan is relative to the robot heading (counter-clockwise); tilt positive = down.
        """
        pan = require_finite("pan [rad]", pan)
        tilt = self._check_tilt(require_finite("tilt [rad]", tilt))
        p.resetJointState(self._pan_tilt, self._pan_index, self._pan_joint_value(pan), physicsClientId=self._client)
        p.resetJointState(self._pan_tilt, self._tilt_index, tilt, physicsClientId=self._client)

    def sensor_pose(self) -> SensorPose:
        """World pose of the beam origin: position (3,) [m], rotation (3, 3); +x = beam."""
        state = self._link_state(self._pan_tilt, self._sensor_link)
        position = np.asarray(state.frame_position, dtype=float)
        return SensorPose(position, _rotation(state.frame_orientation, self._client))

    def ground_tilt(self, max_range: float) -> float:
        """Tilt [rad] (down) at which the beam meets the ground at horizontal ``max_range`` [m]."""
        max_range = require_finite("max range [m]", max_range)
        if max_range <= 0:
            raise GasbenchError(f"max range must be > 0 m, got {max_range}")
        return math.atan2(self._sensor_height, max_range)

    def sweep(
        self,
        center: float,
        fov: float,
        step: float,
        max_range: float,
        tilt: float | None = None,
        num_threads: int = 1,
        aim_height: float | None = None,
    ) -> Sweep:
        """Pan the beam across ``fov`` and cast every beam in one ray batch (after a batch
        of level probes when ``aim_height`` is given; see :func:`cast_rays` for sweeps of
        more than :data:`MAX_RAYS_PER_BATCH` beams).

        Args:
            center: sweep centre [rad], relative to the robot heading.
            fov: angular width [rad], 0 .. 2*pi; beams from ``center - fov/2`` to
                ``center + fov/2`` inclusive, evenly spaced (a full turn drops the last
                beam, which would repeat the first).
            step: largest pan increment [rad], > 0: the sweep takes ``ceil(fov / step)``
                equal steps, exactly ``step`` when ``fov`` is a multiple of it.
            max_range: horizontal reach [m] of each beam, > 0.
            tilt: tilt [rad] (positive = down); ``None`` = :meth:`ground_tilt`.
            num_threads: threads for ``rayTestBatch`` (1 = calling thread).
            aim_height: aim at surfaces [m above the ground]: each pan angle first casts a
                level probe ray; where it meets a wall or machine within ``max_range``
                (horizontal distance d), that beam is tilted down to meet it at this
                height, ``atan((z_sensor - aim_height) / d)`` (within the tilt limits); the
                other beams keep ``tilt``.  An inspector aims the TDLAS at the pipework
                this way, instead of passing over it towards the floor.

        The joint angles are restored afterwards.  Beams ignore the robot's own bodies.
        """
        center = require_finite("sweep centre [rad]", center)
        fov = require_finite("sweep field of view [rad]", fov)
        step = require_finite("sweep step [rad]", step)
        max_range = require_finite("max range [m]", max_range)
        if not 0.0 <= fov <= 2.0 * math.pi + 1e-9:
            raise GasbenchError(f"sweep field of view must be in [0, 2*pi] rad, got {fov}")
        if step <= 0.0:
            raise GasbenchError(f"sweep step must be > 0 rad, got {step}")
        if max_range <= 0.0:
            raise GasbenchError(f"max range must be > 0 m, got {max_range}")
        if tilt is None:
            tilt = self.ground_tilt(max_range)
            steepest = self.tilt_limits[1]
            if tilt > steepest + 1e-9:
                raise GasbenchError(
                    f"max range {max_range} m is too short to aim the beam at the ground from "
                    f"{self._sensor_height} m within the tilt limit {math.degrees(steepest):.0f} deg; "
                    f"use a max range >= {self._sensor_height / math.tan(steepest):.3f} m or pass a tilt"
                )
        tilt = self._check_tilt(require_finite("tilt [rad]", tilt))
        if aim_height is not None:
            aim_height = require_finite("aim height [m]", aim_height)
            if aim_height < 0:
                raise GasbenchError(f"aim height must be >= 0 m above the ground, got {aim_height}")

        # k equal steps of at most ``step`` from edge to edge, centred on the heading
        ratio = fov / step
        k = round(ratio) if abs(ratio - round(ratio)) <= 1e-6 * max(1.0, ratio) else math.ceil(ratio)
        pans = np.linspace(center - 0.5 * fov, center + 0.5 * fov, k + 1) if k > 0 else np.array([center])
        if pans.size > 1 and pans[-1] - pans[0] >= 2 * math.pi - 1e-9:
            pans = pans[:-1]  # a full turn: the last beam would repeat the first
        if pans.size > MAX_BEAMS_PER_SWEEP:
            raise GasbenchError(
                f"sweep of {fov} rad at {step} rad steps has {pans.size} beams; at most {MAX_BEAMS_PER_SWEEP}"
            )

        saved = (self.pan, self.tilt)
        n = pans.size
        tilts = np.full(n, tilt)
        if aim_height is not None:
            # Level probes: where one meets a surface within range, aim that beam at it.
            o0, d0 = self._beam_frames(pans, np.zeros(n))
            probe = cast_rays(self._client, o0, o0 + d0 * (max_range + RANGE_SLACK), num_threads=num_threads)
            wall = (probe.body >= 0) & (probe.body != self._ground_id)
            dist = probe.fraction * (max_range + RANGE_SLACK) * np.hypot(d0[:, 0], d0[:, 1])
            lo, hi = self.tilt_limits
            aimed = np.clip(np.arctan2(o0[:, 2] - aim_height, np.maximum(dist, 1e-6)), lo, hi)
            tilts = np.where(wall, aimed, tilts)
        # Beam origin and direction of every pan angle, from the sensor link's world frame.
        origins, directions = self._beam_frames(pans, tilts)
        p.resetJointState(self._pan_tilt, self._pan_index, saved[0], physicsClientId=self._client)
        p.resetJointState(self._pan_tilt, self._tilt_index, saved[1], physicsClientId=self._client)
        horizontal = np.hypot(directions[:, 0], directions[:, 1])
        if np.any(horizontal < 1e-9):
            raise GasbenchError(f"tilt {tilt} rad points the beam vertically; horizontal reach is undefined")
        nominal = max_range / horizontal  # slant length to the range limit [m]
        hits = cast_rays(
            self._client, origins, origins + directions * (nominal + RANGE_SLACK)[:, None], num_threads=num_threads
        )
        hit = hits.body >= 0
        length = np.where(hit, hits.fraction * (nominal + RANGE_SLACK), nominal)
        ends = origins + directions * length[:, None]
        return Sweep(
            pan=pans,
            origin=origins,
            direction=directions,
            end=ends,
            length=length,
            hit_body=hits.body,
            hit_ground=hit & (hits.body == self._ground_id),
            tilt=float(tilt),
            max_range=max_range,
            tilts=tilts,
        )

    # -- internals ---------------------------------------------------------------------
    def _beam_frames(self, pans: np.ndarray, tilts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Beam origins (n, 3) [m] and unit directions at each (pan, tilt) [rad] (joints moved)."""
        n = pans.size
        origins = np.empty((n, 3))
        quaternions = np.empty((n, 4))
        body, client, pan_joint, link = self._pan_tilt, self._client, self._pan_index, self._sensor_link
        last_tilt = None
        for i, (pan, t) in enumerate(zip(pans.tolist(), tilts.tolist(), strict=True)):
            if t != last_tilt:
                p.resetJointState(body, self._tilt_index, t, physicsClientId=client)
                last_tilt = t
            p.resetJointState(body, pan_joint, self._pan_joint_value(pan), physicsClientId=client)
            state = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
            origins[i] = state[4]
            quaternions[i] = state[5]
        return origins, _x_axes(quaternions)

    def _check_tilt(self, tilt: float) -> float:
        lo, hi = self.tilt_limits
        if not lo - 1e-9 <= tilt <= hi + 1e-9:
            raise GasbenchError(
                f"tilt {tilt:.4f} rad ({math.degrees(tilt):.1f} deg) outside the tilt joint range "
                f"[{lo:.4f}, {hi:.4f}] rad ([{math.degrees(lo):.0f}, {math.degrees(hi):.0f}] deg, positive = down)"
            )
        return min(max(tilt, lo), hi)

    def _pan_joint_value(self, pan: float) -> float:
        """Pan relative to the heading -> joint value inside the pan limits (same direction)."""
        lo, hi = self.pan_limits
        tol = 1e-6  # the URDF's +-pi limits are rounded
        for value in (pan, _wrap(pan), _wrap(pan) + 2.0 * math.pi):
            if lo - tol <= value <= hi + tol:
                return min(max(value, lo), hi)
        raise GasbenchError(
            f"pan {pan:.4f} rad is outside the pan joint range [{lo:.4f}, {hi:.4f}] rad even after wrapping"
        )

    def _link_state(self, body: int, link: int) -> LinkState:
        return LinkState.from_pybullet(
            p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=self._client)
        )

    def _reset_base_frame(self, body: int, position: Sequence[float], orientation: Sequence[float]) -> None:
        """Put the base's URDF link frame (not its COM, which PyBullet's base pose is) at a pose."""
        com_pos, com_orn = self._base_inertial[body]
        pos, orn = p.multiplyTransforms(
            [float(v) for v in position], orientation, com_pos, com_orn, physicsClientId=self._client
        )
        p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=self._client)
        p.resetBaseVelocity(body, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), physicsClientId=self._client)
