"""A differential-drive base with a rigidly mounted camera, in pybullet (the Clearpath Husky model).

The base is a unicycle: its command is ``qdot = (v, omega)`` at its axle's centre (``v`` along
the base's forward axis x_e, ``omega`` about its vertical z_e), integrated as ViSP's
``vpSimulatorPioneer`` does (``vmserv._core.UnicycleBase``; the C++ tests check the two
trajectories agree). The camera's mount ``eMc`` is taken from the start pose: the camera keeps
its height and pitch as they are there, the axle's centre starts under it, and the base's forward
direction is the camera's +y axis for an upward-looking camera (the image's downward direction)
or the horizontal projection of the optical axis for a forward-looking one. A downward-looking
camera (on a mast, looking at the floor) is treated as an upward-looking one: its +y axis.

The robot's Jacobian is ``J = cVe eJe`` (6, 2): a camera twist outside its span (a sideways,
vertical or tilting component) cannot be executed and :meth:`MobileBase.apply_twist` refuses it
(``ValueError``). Wheel speeds and accelerations are limited: a command beyond them is scaled
down, its direction kept (``RobotStatus.WHEEL_LIMIT``); a motion leaving the workspace is not
made (``RobotStatus.BLOCKED``).

pybullet moves the Husky's body kinematically (its pose and wheel joints are set every step) so
that its pose and velocities can be read back as the simulator's truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet_data

from vmserv import _core
from vmserv.robots.mobile_view import MobileExternalView
from vmserv.robots.pybullet_output import pb, pybullet_output_to_log
from vmserv.robots.robot import RobotStatus, check_pose, check_twist

__all__ = ["MobileBase", "MobileStepReport", "mount_from_start"]

#: the Husky's wheel radius and the distance between its left and right wheels (m)
WHEEL_RADIUS = 0.17775
TRACK_WIDTH = 0.5708
#: an optical axis within this cosine of the vertical is an upward-looking camera
UPWARD_COS = 0.7


@dataclass(frozen=True)
class MobileStepReport:
    """Figures of the last :meth:`MobileBase.apply_twist` call.

    Attributes
    ----------
    status : RobotStatus
    scale : float
        Fraction of the commanded (v, omega) executed (1: as commanded; with an acceleration limit
        that only allows slowing down, the previous command's fraction).
    commanded : (2,) float
        (v [m/s], omega [rad/s]) of the twist.
    executed : (2,) float
        (v, omega) applied.
    wheel_speeds : (2,) float
        Left and right wheel speeds applied (rad/s).
    """

    status: RobotStatus
    scale: float
    commanded: np.ndarray
    executed: np.ndarray
    wheel_speeds: np.ndarray


def mount_from_start(start_wMc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The base's start pose ``wMe`` and the camera mount ``eMc`` (both (4, 4)) of a start pose.

    The base frame e has x forward, z up, its origin at the axle's centre on the floor z = 0,
    under the camera.

    Raises
    ------
    ValueError
        If the camera is below the floor, or looks down too steeply to give a forward direction.
    """
    wMc = check_pose(start_wMc, "start_wMc")
    R = wMc[:3, :3]
    if wMc[2, 3] <= 0.0:
        raise ValueError(f"start_wMc: the camera must be above the floor z = 0, got {wMc[2, 3]}")
    forward = R[:, 1] if abs(R[2, 2]) >= UPWARD_COS else R[:, 2]
    f = forward[:2]
    if np.linalg.norm(f) < 0.1:
        raise ValueError(
            "start_wMc: no forward direction (the optical axis must look up, or have a horizontal "
            "component)"
        )
    yaw = float(np.arctan2(f[1], f[0]))
    wMe = _base_pose(wMc[0, 3], wMc[1, 3], yaw)
    return wMe, np.linalg.inv(wMe) @ wMc


def _base_pose(x: float, y: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    M = np.eye(4)
    M[:2, :2] = [[c, -s], [s, c]]
    M[0, 3], M[1, 3] = x, y
    return M


class MobileBase(MobileExternalView):
    """The Husky with a rigid camera mount (see the module docstring).

    Parameters
    ----------
    start_wMc : (4, 4) array_like
        The camera's start pose; it fixes the mount (``mount_from_start``).
    max_wheel_speed : float
        Largest wheel speed (rad/s).
    max_wheel_acceleration : float
        Largest change of a wheel's speed per second (rad/s^2).
    workspace : (xmin, xmax, ymin, ymax) or None
        Where the axle's centre may go (m); None: anywhere.
    feasibility_tolerance : float
        Largest norm of a twist's component outside the span of J accepted (m/s or rad/s).
    """

    def __init__(
        self,
        start_wMc: np.ndarray,
        *,
        max_wheel_speed: float = 4.0,
        max_wheel_acceleration: float = 8.0,
        workspace: tuple[float, float, float, float] | None = None,
        feasibility_tolerance: float = 1e-9,
    ) -> None:
        if not max_wheel_speed > 0.0 or not max_wheel_acceleration > 0.0:
            raise ValueError("max_wheel_speed and max_wheel_acceleration must be positive")
        self.max_wheel_speed = float(max_wheel_speed)
        self.max_wheel_acceleration = float(max_wheel_acceleration)
        self.workspace = None if workspace is None else tuple(float(w) for w in workspace)
        self._tol = float(feasibility_tolerance)
        wMe, self._eMc = mount_from_start(start_wMc)
        self._cVe = np.array(_core.velocity_twist_matrix(np.linalg.inv(self._eMc)))
        self._eJe = np.array(_core.UnicycleBase.eJe())
        self._J = self._cVe @ self._eJe
        self._J_pinv = np.linalg.pinv(self._J)
        self._base = _core.UnicycleBase()
        self._wheels = np.zeros(2)
        self._wheel_angles = np.zeros(2)
        self._trail: list[np.ndarray] = []
        with pybullet_output_to_log():  # the Husky's links without inertia: warnings, to the log
            self._cid = pb.connect(pb.DIRECT)
        self._closed = False
        try:
            pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self._cid)
            with pybullet_output_to_log():
                self._body = pb.loadURDF("husky/husky.urdf", physicsClientId=self._cid)
            names = [
                pb.getJointInfo(self._body, j, physicsClientId=self._cid)[1].decode()
                for j in range(pb.getNumJoints(self._body, physicsClientId=self._cid))
            ]
            self._left = [names.index(n) for n in ("front_left_wheel", "rear_left_wheel")]
            self._right = [names.index(n) for n in ("front_right_wheel", "rear_right_wheel")]
            self._set_base(wMe[0, 3], wMe[1, 3], float(np.arctan2(wMe[1, 0], wMe[0, 0])))
        except Exception:
            self.close()
            raise
        self._last = MobileStepReport(RobotStatus.OK, 1.0, np.zeros(2), np.zeros(2), np.zeros(2))

    # ------------------------------------------------------------------ the robot's model
    @property
    def eMc(self) -> np.ndarray:
        """The camera mount (4, 4): the camera in the base frame."""
        return self._eMc.copy()

    @property
    def cVe(self) -> np.ndarray:
        """(6, 6): a base-frame twist to the camera frame."""
        return self._cVe.copy()

    @property
    def eJe(self) -> np.ndarray:
        """(6, 2): qdot = (v, omega) to the base-frame twist [v 0 0 0 0 omega]."""
        return self._eJe.copy()

    @property
    def qdot_max(self) -> np.ndarray:
        """(2,) bounds on |v| and |omega| within which both wheels stay within their speed limit."""
        rw = WHEEL_RADIUS * self.max_wheel_speed
        return np.array([0.5 * rw, rw / TRACK_WIDTH])

    def robot_jacobian(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, _core.RobotKind]:
        """``(cVe (6, 6), eJe (6, 2), qdot_max (2,), RobotKind.UNICYCLE)`` for
        ``Controller.set_robot_jacobian``."""
        return self.cVe, self.eJe, self.qdot_max, _core.RobotKind.UNICYCLE

    @staticmethod
    def wheel_speeds(qdot: np.ndarray) -> np.ndarray:
        """Left and right wheel speeds (2,) rad/s of qdot = (v, omega)."""
        v, w = float(qdot[0]), float(qdot[1])
        return np.array([v - 0.5 * TRACK_WIDTH * w, v + 0.5 * TRACK_WIDTH * w]) / WHEEL_RADIUS

    @staticmethod
    def base_velocity(wheels: np.ndarray) -> np.ndarray:
        """(v, omega) (2,) of left and right wheel speeds (rad/s)."""
        left, right = float(wheels[0]) * WHEEL_RADIUS, float(wheels[1]) * WHEEL_RADIUS
        return np.array([0.5 * (left + right), (right - left) / TRACK_WIDTH])

    # ------------------------------------------------------------------ state
    @property
    def last_step(self) -> MobileStepReport:
        return self._last

    def last_status(self) -> RobotStatus:
        """The status of the last :meth:`apply_twist` (``OK`` after a reset)."""
        return self._last.status

    def true_pose(self) -> np.ndarray:
        """``wMc`` (4, 4) as pybullet has it: the simulator's base pose and the camera mount
        (:meth:`pose` is the kinematic model's)."""
        return self.base_pose() @ self.eMc

    def simulator_truth(self) -> dict[str, float]:
        """The largest of the four wheels' joint speeds (rad/s) and the base's lateral speed
        (m/s, zero for wheels that do not slip) as pybullet has them, and the wheel speed limit."""
        lin, _ = self.simulator_velocity()
        return {
            "max_wheel_speed_rad_s": float(np.abs(self.simulator_wheel_speeds()).max()),
            "wheel_speed_limit_rad_s": self.max_wheel_speed,
            "max_lateral_speed_m_s": abs(float(self.base_pose()[:2, 1] @ lin[:2])),
        }

    @property
    def base_state(self) -> tuple[float, float, float]:
        """(x, y, theta) of the axle's centre and heading (m, m, rad)."""
        return tuple(self._base.state)

    def base_pose(self) -> np.ndarray:
        """wMe (4, 4) as pybullet has it (the simulator's truth)."""
        pos, orn = pb.getBasePositionAndOrientation(self._body, physicsClientId=self._cid)
        M = np.eye(4)
        M[:3, :3] = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        M[:3, 3] = pos
        return M

    def simulator_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """The base's linear (3,) and angular (3,) velocities in the world, from pybullet."""
        lin, ang = pb.getBaseVelocity(self._body, physicsClientId=self._cid)
        return np.array(lin), np.array(ang)

    def simulator_wheel_speeds(self) -> np.ndarray:
        """The four wheels' joint speeds (rad/s) from pybullet: front-left, rear-left,
        front-right, rear-right."""
        joints = self._left + self._right
        return np.array(
            [pb.getJointState(self._body, j, physicsClientId=self._cid)[1] for j in joints]
        )

    @property
    def trajectory(self) -> np.ndarray:
        """(N, 2) positions of the axle's centre so far."""
        return np.array(self._trail) if self._trail else np.zeros((0, 2))

    def pose(self) -> np.ndarray:
        """``wMc`` (4, 4): the camera in the world."""
        return self._base_pose_model() @ self._eMc

    def _base_pose_model(self) -> np.ndarray:
        return np.array(self._base.pose)

    def _set_base(self, x: float, y: float, yaw: float) -> None:
        self._base.set_state(x, y, yaw)
        self._sync(np.zeros(2), 0.0)
        self._trail = [np.array([x, y])]

    def _sync(self, qdot: np.ndarray, dt: float) -> None:
        x, y, yaw = self._base.state
        orn = pb.getQuaternionFromEuler([0.0, 0.0, yaw])
        pb.resetBasePositionAndOrientation(self._body, [x, y, 0.0], orn, physicsClientId=self._cid)
        lin = [qdot[0] * np.cos(yaw), qdot[0] * np.sin(yaw), 0.0]
        pb.resetBaseVelocity(self._body, lin, [0.0, 0.0, qdot[1]], physicsClientId=self._cid)
        self._wheel_angles += self._wheels * dt
        for side, joints in ((0, self._left), (1, self._right)):
            for j in joints:
                pb.resetJointState(
                    self._body,
                    j,
                    self._wheel_angles[side],
                    self._wheels[side],
                    physicsClientId=self._cid,
                )

    # ------------------------------------------------------------------ commands
    def twist_to_qdot(self, twist: np.ndarray) -> np.ndarray:
        """(v, omega) (2,) of a camera twist (6,); ``ValueError`` if the twist has a component
        outside the span of J (beyond ``feasibility_tolerance``)."""
        qdot = self._J_pinv @ twist
        off = float(np.linalg.norm(twist - self._J @ qdot))
        if off > self._tol * (1.0 + float(np.linalg.norm(twist))):
            raise ValueError(
                f"twist {np.round(twist, 9).tolist()} has a component of norm {off:.3g} the base "
                "cannot execute (a differential drive moves only along its forward axis and turns "
                "about its vertical)"
            )
        return qdot

    def _accel_scale(self, wheels: np.ndarray, dt: float) -> float | None:
        """Largest s in [0, 1] with |s wheels - previous| <= a dt per wheel, or None."""
        a = self.max_wheel_acceleration * dt
        lo, hi = 0.0, 1.0
        for c, p in zip(wheels, self._wheels):
            if abs(c) < 1e-15:
                if abs(p) > a:
                    return None
                continue
            s1, s2 = sorted(((p - a) / c, (p + a) / c))
            lo, hi = max(lo, s1), min(hi, s2)
        return hi if hi >= lo else None

    def apply_twist(self, twist: np.ndarray, dt: float) -> RobotStatus:
        """Move the camera by ``twist`` (6,) (camera frame) for ``dt`` s through the wheels.

        Raises
        ------
        ValueError
            For a bad twist or dt, or a twist the base cannot execute (see :meth:`twist_to_qdot`).
        """
        v, step = check_twist(twist, dt)
        qdot = self.twist_to_qdot(v)
        wheels = self.wheel_speeds(qdot)
        status, scale = RobotStatus.OK, 1.0
        peak = float(np.max(np.abs(wheels)))
        if peak > self.max_wheel_speed:
            scale = self.max_wheel_speed / peak
            status = RobotStatus.WHEEL_LIMIT
        s = self._accel_scale(scale * wheels, step)
        if s is None:  # only slowing down is possible: keep the previous command's direction
            prev = float(np.max(np.abs(self._wheels)))
            keep = max(0.0, 1.0 - self.max_wheel_acceleration * step / prev)
            applied = keep * self._wheels
            scale, status = 0.0, RobotStatus.WHEEL_LIMIT
        else:
            if s < 1.0:
                status = RobotStatus.WHEEL_LIMIT
            scale *= s
            applied = scale * wheels
        executed = self.base_velocity(applied)
        x, y, yaw = self._base.state
        nx, ny = x + executed[0] * np.cos(yaw) * step, y + executed[0] * np.sin(yaw) * step
        if self.workspace is not None:
            xmin, xmax, ymin, ymax = self.workspace
            if not (xmin <= nx <= xmax and ymin <= ny <= ymax):
                self._wheels = np.zeros(2)
                self._sync(np.zeros(2), 0.0)
                self._last = MobileStepReport(
                    RobotStatus.BLOCKED, 0.0, qdot, np.zeros(2), np.zeros(2)
                )
                return RobotStatus.BLOCKED
        self._wheels = applied
        self._base.apply_velocity(float(executed[0]), float(executed[1]), step)
        self._sync(executed, step)
        self._trail.append(np.array(self._base.state[:2]))
        self._last = MobileStepReport(status, scale, qdot, executed, applied.copy())
        return status

    def reset(self, wMc: np.ndarray) -> None:
        """Put the base so that its camera is at ``wMc`` (4, 4), wheels stopped.

        Raises
        ------
        ValueError
            If ``wMc`` is not reachable with this mount (another height, pitch or roll).
        """
        wMe, eMc = mount_from_start(wMc)
        if np.abs(eMc - self._eMc).max() > 1e-6:
            raise ValueError("wMc: not reachable with this mount (height, pitch or roll differ)")
        self._wheels = np.zeros(2)
        self._set_base(wMe[0, 3], wMe[1, 3], float(np.arctan2(wMe[1, 0], wMe[0, 0])))

    def close(self) -> None:
        """Disconnect from pybullet (idempotent)."""
        if not getattr(self, "_closed", True):
            self._closed = True
            pb.disconnect(physicsClientId=self._cid)
            self._close_view()

    def __enter__(self) -> MobileBase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
