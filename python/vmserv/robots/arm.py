"""The pybullet arm: a KUKA LBR iiwa hung from an XY gantry, carrying the eye-in-hand camera.

The robot (``data/robots/gantry_iiwa.urdf``) is two prismatic gantry joints (x, y) carrying an
upside-down iiwa (7 revolute joints): 9 joints for a 6-DOF camera task. The gantry gives the
reach a scene of a few metres needs (the default rails cover about 3.0 m x 2.4 m of camera
positions around ``base_xy``); the arm gives the orientation and the fine motion.

Motion is kinematic and deterministic: a camera twist becomes joint velocities through the
flange Jacobian and the hand-eye twist transform (``v_e = eVc v_c``, weighted damped least
squares, a null-space pull toward a rest posture), the joints are integrated with
``resetJointState`` in sub-steps of at most ``max_substep`` seconds, and each sub-step tracks the
exact exponential-map target ``wMc0 @ expmap(s * v * t)`` in closed loop. Limits (position with a
margin, velocity) are enforced here (pybullet does not), by scaling the whole joint velocity
vector (direction kept). Near a singularity the motion slows down, and halts before one, as
MoveIt Servo does. See docs/robot.md.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet_data

from vmserv.geometry.poses import (
    invert_pose,
    pose_distance,
    quaternion_from_rotation,
    rotation_from_quaternion,
    se3_exp,
    se3_log,
    vector_from_pose,
    velocity_twist_matrix,
)
from vmserv.robots.arm_view import ArmExternalView
from vmserv.robots.pybullet_output import pb, pybullet_output_to_log
from vmserv.robots.robot import RobotStatus, check_pose, check_twist

__all__ = ["ArmStepReport", "PybulletArm", "URDF_PATH"]

URDF_PATH = Path(__file__).resolve().parents[1] / "data" / "robots" / "gantry_iiwa.urdf"
_EE_LINK = "lbr_iiwa_link_7"
_CAMERA_LINK = "camera_optical"
# Rest posture of the iiwa's joints (rad): elbow bent, flange pointing straight down, the camera
# 0.8 m above the plane when the gantry carriage is at 1.95 m.
_ARM_REST = np.array([0.0, 0.716, 0.0, 1.432, 0.0, 0.716, 0.0])
# Null-space posture gains per arm joint (1/s): joints 1 and 7 turn the camera about the
# vertical and are left almost free; the others are pulled back to the rest posture.
_ARM_POSTURE_GAIN = np.array([0.1, 1.0, 1.0, 1.0, 1.0, 1.0, 0.1])


@dataclass(frozen=True)
class ArmStepReport:
    """Figures of the last :meth:`PybulletArm.apply_twist` call.

    Attributes
    ----------
    status : RobotStatus
    scale : float
        Fraction of the commanded motion performed, in [0, 1] (1: as commanded).
    sigma_min : float
        Smallest singular value of the flange Jacobian (6, n) at the start of the step.
    limiting_joint : str or None
        The joint whose position or velocity limit set ``scale`` (JOINT_LIMIT only).
    substeps : int
        Number of integration sub-steps.
    """

    status: RobotStatus
    scale: float
    sigma_min: float
    limiting_joint: str | None
    substeps: int


class PybulletArm(ArmExternalView):
    """The gantry iiwa in a pybullet DIRECT-mode simulation (see the module docstring).

    Parameters
    ----------
    base_xy : (2,) float
        World position (m) of the gantry's zero: the rails' middle.
    rail_x, rail_y : (lower, upper) or None
        Travel of the gantry joints (m, relative to ``base_xy``); default: the URDF's
        [-1.5, 1.5] and [-1.2, 1.2].
    joint_margin : float
        Distance (rad, or m for the rails) kept from every position limit.
    max_substep : float
        Longest integration sub-step (s).
    sigma_slowdown, sigma_halt : float
        Smallest singular value of the flange Jacobian below which the motion slows down
        (linearly) and halts, when it approaches the singularity.
    nullspace_gain : float
        Gain (1/s) of the null-space pull of the arm joints toward the rest posture.
    """

    def __init__(
        self,
        *,
        base_xy: tuple[float, float] = (0.0, 0.0),
        rail_x: tuple[float, float] | None = None,
        rail_y: tuple[float, float] | None = None,
        joint_margin: float = 0.05,
        max_substep: float = 0.01,
        sigma_slowdown: float = 0.12,
        sigma_halt: float = 0.04,
        nullspace_gain: float = 1.0,
    ) -> None:
        if not 0.0 < sigma_halt < sigma_slowdown:
            raise ValueError(
                f"need 0 < sigma_halt < sigma_slowdown, got {sigma_halt}, {sigma_slowdown}"
            )
        if max_substep <= 0.0:
            raise ValueError(f"max_substep must be positive, got {max_substep}")
        self._margin = float(joint_margin)
        self._max_substep = float(max_substep)
        self._sigma_slow = float(sigma_slowdown)
        self._sigma_halt = float(sigma_halt)
        self._null_gain = float(nullspace_gain)
        self._base_xy = np.array(base_xy, dtype=float)

        self._workdir = Path(tempfile.mkdtemp(prefix="vmserv-arm-"))
        with pybullet_output_to_log():
            self._cid = pb.connect(pb.DIRECT)
        self._closed = False
        try:
            with pybullet_output_to_log():
                self._load(rail_x, rail_y)
        except Exception:
            self.close()
            raise
        self._quads: list[int] = []
        self._decor: list[int] = []
        #: keywords of :meth:`render_external` for :meth:`external_view` (set by ``show_scene``)
        self._scene_view: dict[str, Any] = {}
        self._trail: list[np.ndarray] = []
        self._last = ArmStepReport(RobotStatus.OK, 1.0, self._sigma_min(self._q), None, 0)

    # ------------------------------------------------------------------ set-up
    def _load(self, rail_x, rail_y) -> None:
        urdf = self._workdir / URDF_PATH.name
        shutil.copyfile(URDF_PATH, urdf)
        meshes = Path(pybullet_data.getDataPath()) / "kuka_iiwa"
        try:
            os.symlink(meshes, self._workdir / "kuka_iiwa", target_is_directory=True)
        except OSError:  # no symbolic links here: copy the meshes
            shutil.copytree(meshes / "meshes", self._workdir / "kuka_iiwa" / "meshes")
        self._body = pb.loadURDF(
            str(urdf),
            basePosition=[self._base_xy[0], self._base_xy[1], 0.0],
            useFixedBase=True,
            physicsClientId=self._cid,
        )
        joints, names, lower, upper, vmax, prismatic = [], [], [], [], [], []
        links: dict[str, int] = {}
        for j in range(pb.getNumJoints(self._body, physicsClientId=self._cid)):
            info = pb.getJointInfo(self._body, j, physicsClientId=self._cid)
            links[info[12].decode()] = j
            if info[2] in (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC):
                joints.append(j)
                names.append(info[1].decode())
                lower.append(info[8])
                upper.append(info[9])
                vmax.append(info[11])
                prismatic.append(info[2] == pb.JOINT_PRISMATIC)
        self._joints = joints
        self.joint_names: list[str] = names
        self._lower = np.array(lower)
        self._upper = np.array(upper)
        self._vmax = np.array(vmax)
        self._prismatic = np.array(prismatic)
        for name, rail in (("gantry_x", rail_x), ("gantry_y", rail_y)):
            if rail is not None:
                i = names.index(name)
                if not rail[0] < rail[1]:
                    raise ValueError(f"{name} travel must be (lower, upper), got {rail}")
                self._lower[i], self._upper[i] = float(rail[0]), float(rail[1])
        self._ee = links[_EE_LINK]
        self._cam = links[_CAMERA_LINK]
        n = len(joints)
        self._n = n
        self._rest = np.zeros(n)
        self._rest[-7:] = _ARM_REST
        self._posture_gain = np.zeros(n)
        self._posture_gain[-7:] = _ARM_POSTURE_GAIN
        # Gantry joints are cheaper in the weighted least squares: they carry the translation.
        self._base_weight = np.where(self._prismatic, 2.0, 1.0)
        # Soft zone where a joint's weight fades toward its limit.
        self._soft = np.where(self._prismatic, 0.15, 0.35)
        self._bound_lo = self._lower + self._margin
        self._bound_hi = self._upper - self._margin
        self._q = np.clip(self._rest.copy(), self._bound_lo, self._bound_hi)
        self._set_q(self._q)
        wMe, wMc = self._link_pose(self._ee), self._link_pose(self._cam)
        self._eMc = invert_pose(wMe) @ wMc
        self._eVc = velocity_twist_matrix(self._eMc)

    def close(self) -> None:
        """Disconnect from pybullet and delete the temporary files (idempotent)."""
        if getattr(self, "_closed", True):
            return
        self._closed = True
        try:
            pb.disconnect(physicsClientId=self._cid)
        except pb.error:
            pass
        shutil.rmtree(self._workdir, ignore_errors=True)

    def __enter__(self) -> PybulletArm:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - depends on the garbage collector
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ state
    @property
    def eMc(self) -> np.ndarray:
        """Hand-eye transform (4, 4): the camera frame in the flange (link 7) frame."""
        return self._eMc.copy()

    @property
    def joint_positions(self) -> np.ndarray:
        """Joint positions (n,) (m for the gantry, rad for the arm), in ``joint_names`` order."""
        return self._q.copy()

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower (n,), upper (n,)) position limits; the arm keeps ``joint_margin`` from them."""
        return self._lower.copy(), self._upper.copy()

    @property
    def velocity_limits(self) -> np.ndarray:
        """Joint velocity limits (n,) (m/s, rad/s)."""
        return self._vmax.copy()

    @property
    def joint_margin(self) -> float:
        return self._margin

    @property
    def last_step(self) -> ArmStepReport:
        """Figures of the last :meth:`apply_twist`."""
        return self._last

    def last_status(self) -> RobotStatus:
        """The status of the last :meth:`apply_twist` (``OK`` after a reset)."""
        return self._last.status

    def true_pose(self) -> np.ndarray:
        """``wMc`` (4, 4): the arm's forward kinematics in pybullet, as :meth:`pose`."""
        return self.pose()

    def simulator_truth(self) -> dict[str, float]:
        """None beyond the pose: the arm's motion is kinematic (docs/robot.md)."""
        return {}

    @staticmethod
    def options_for_scene(scene: Any) -> dict[str, Any]:
        """The keyword arguments that put the arm where it reaches ``scene``: its gantry centred
        on the scene's photographs (``base_xy``)."""
        xmin, ymin, xmax, ymax = scene.bounds()
        return {"base_xy": ((xmin + xmax) / 2, (ymin + ymax) / 2)}

    @property
    def trajectory(self) -> np.ndarray:
        """Camera positions (k, 3) in the world frame since the last :meth:`reset`."""
        return np.array(self._trail).reshape(-1, 3)

    def pose(self) -> np.ndarray:
        """``wMc`` (4, 4): the camera's pose in the world frame."""
        return self._link_pose(self._cam)

    def set_joint_positions(self, q: np.ndarray) -> None:
        """Put the joints at ``q`` (n,) (clipped into the limits minus the margin)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self._n,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be finite with shape ({self._n},), got {q.shape}")
        self._q = np.clip(q, self._bound_lo, self._bound_hi)
        self._set_q(self._q)
        self._trail = [self.pose()[:3, 3]]

    def _set_q(self, q: np.ndarray) -> None:
        for j, qj in zip(self._joints, q):
            pb.resetJointState(self._body, j, float(qj), physicsClientId=self._cid)

    def _link_pose(self, link: int) -> np.ndarray:
        s = pb.getLinkState(
            self._body, link, computeForwardKinematics=True, physicsClientId=self._cid
        )
        m = np.eye(4)
        m[:3, :3] = rotation_from_quaternion(s[5])
        m[:3, 3] = s[4]
        return m

    # ------------------------------------------------------------------ Jacobians
    def _world_jacobian(self, link: int, q: np.ndarray) -> np.ndarray:
        """(6, n) [linear; angular] Jacobian of ``link``'s origin, world frame, at ``q``."""
        zeros = [0.0] * self._n
        lin, ang = pb.calculateJacobian(
            self._body, link, [0.0, 0.0, 0.0], list(map(float, q)), zeros, zeros,
            physicsClientId=self._cid,
        )  # fmt: skip
        return np.vstack([np.asarray(lin), np.asarray(ang)])

    def flange_jacobian(self) -> np.ndarray:
        """``eJe`` (6, n): flange twist (flange frame) per joint velocity, at the current joints."""
        eRw = self._link_pose(self._ee)[:3, :3].T
        jw = self._world_jacobian(self._ee, self._q)
        return np.vstack([eRw @ jw[:3], eRw @ jw[3:]])

    def camera_jacobian(self) -> np.ndarray:
        """``cJc`` (6, n) = cVe eJe: camera twist (camera frame) per joint velocity."""
        return velocity_twist_matrix(invert_pose(self._eMc)) @ self.flange_jacobian()

    def _sigma_min(self, q: np.ndarray) -> float:
        # Singular values are unchanged by the rotation world -> flange frame.
        return float(np.linalg.svd(self._world_jacobian(self._ee, q), compute_uv=False)[-1])

    def _approaching_singularity(self, v_e: np.ndarray, sigma: float) -> bool:
        """Whether the flange twist ``v_e`` (6,) (flange frame) moves toward the singularity.

        As MoveIt Servo: the task direction of the smallest singular value (u, world frame)
        is signed by a small joint step along its joint direction (does sigma grow or shrink?),
        and the motion approaches the singularity when its twist has a component toward it.
        """
        jw = self._world_jacobian(self._ee, self._q)
        u_svd, _, vt = np.linalg.svd(jw, full_matrices=False)
        u, dq = u_svd[:, -1], vt[-1]  # jw @ dq = sigma * u
        plus, minus = self._sigma_min(self._q + 0.01 * dq), self._sigma_min(self._q - 0.01 * dq)
        toward = u if plus < minus else -u
        wRe = self._link_pose(self._ee)[:3, :3]
        v_w = np.concatenate([wRe @ v_e[:3], wRe @ v_e[3:]])
        return float(toward @ v_w) > 0.0

    # ------------------------------------------------------------------ twist -> joints
    def _joint_velocity(
        self, eJe: np.ndarray, v_e: np.ndarray, sigma: float, posture: bool = True
    ) -> np.ndarray:
        """Weighted damped least squares plus the null-space posture term: qdot (n,)."""
        eps = self._sigma_slow
        lam2 = 0.0 if sigma >= eps else (0.05**2) * (1.0 - (sigma / eps) ** 2)
        w = self._base_weight.copy()
        qdot = np.zeros(self._n)
        for _ in range(2):  # second pass: fade the joints heading into their soft zone
            jw = eJe * w
            jwj = jw @ eJe.T
            qdot_task = jw.T @ np.linalg.solve(jwj + (lam2 + 1e-12) * np.eye(6), v_e)
            z = self._limit_repulsion()
            if posture:
                z = z + self._posture_gain * self._null_gain * (self._rest - self._q)
            # Undamped projector: the posture term must not leak into the task near singularities.
            proj = np.eye(self._n) - jw.T @ np.linalg.solve(jwj + 1e-12 * np.eye(6), eJe)
            qdot = qdot_task + proj @ z
            fade = self._fade(qdot)
            if np.all(fade >= 1.0):
                break
            w = self._base_weight * fade
        return qdot

    def _fade(self, qdot: np.ndarray) -> np.ndarray:
        """Per joint weight factor in (0, 1]: small in the soft zone when heading to the limit."""
        d = np.where(qdot > 0.0, self._bound_hi - self._q, self._q - self._bound_lo)
        return np.clip(d / self._soft, 1e-3, 1.0)

    def _limit_repulsion(self) -> np.ndarray:
        """Null-space velocity (n,) pushing the joints out of their soft zones."""
        up = np.clip(self._soft - (self._bound_hi - self._q), 0.0, None)
        down = np.clip(self._soft - (self._q - self._bound_lo), 0.0, None)
        return 2.0 * (down - up)

    def _limit_scale(self, qdot: np.ndarray, dt: float) -> tuple[float, int | None]:
        """Largest s in [0, 1] keeping q + s qdot dt inside the bounds and |s qdot| <= vmax."""
        s, who = 1.0, None
        with np.errstate(divide="ignore", invalid="ignore"):
            sv = np.where(np.abs(qdot) > 0, self._vmax / np.abs(qdot), np.inf)
            room = np.where(qdot > 0, self._bound_hi - self._q, self._q - self._bound_lo)
            sp = np.where(np.abs(qdot) > 0, np.maximum(room, 0.0) / (np.abs(qdot) * dt), np.inf)
        for arr in (sv, sp):
            i = int(np.argmin(arr))
            if arr[i] < s:
                s, who = float(arr[i]), i
        return max(s, 0.0), who

    def apply_twist(self, twist: np.ndarray, dt: float) -> RobotStatus:
        """Move the camera by ``twist`` (6,) (camera frame, m/s, rad/s) for ``dt`` seconds.

        Returns the step's :class:`RobotStatus`; :attr:`last_step` has the figures. The camera
        ends at ``wMc @ expmap(s * twist * dt)`` with ``s`` = ``last_step.scale`` (1 when OK).
        """
        v_c, dt = check_twist(twist, dt)
        wMc0 = self.pose()
        eJe = self.flange_jacobian()
        sigma = self._sigma_min(self._q)
        qdot0 = self._joint_velocity(eJe, self._eVc @ v_c, sigma)

        status, scale, who = RobotStatus.OK, 1.0, None
        # Singularity: slow down (linearly in sigma) and halt, only when approaching it.
        if sigma < self._sigma_slow and np.any(v_c):
            if self._approaching_singularity(self._eVc @ v_c, sigma):
                if sigma <= self._sigma_halt:
                    self._last = ArmStepReport(RobotStatus.SINGULARITY_HALT, 0.0, sigma, None, 0)
                    self._trail.append(wMc0[:3, 3])
                    return RobotStatus.SINGULARITY_HALT
                # From 1 at sigma_slowdown to 0.1 at sigma_halt, so that the halt is reached.
                frac = (sigma - self._sigma_halt) / (self._sigma_slow - self._sigma_halt)
                scale = 0.1 + 0.9 * frac
                status = RobotStatus.SINGULARITY_SLOWDOWN
        s_lim, who_i = self._limit_scale(qdot0 * scale, dt)
        if s_lim < 1.0 - 1e-9:
            scale *= 0.97 * s_lim  # a little headroom: the sub-steps' joint velocities vary
            status, who = RobotStatus.JOINT_LIMIT, self.joint_names[who_i]

        n_sub = max(1, math.ceil(dt / self._max_substep - 1e-9))
        h = dt / n_sub
        v_scaled = v_c * scale
        clipped = False
        for k in range(1, n_sub + 1):
            target = wMc0 @ se3_exp(v_scaled * (k * h))
            xi = se3_log(invert_pose(self.pose()) @ target) / h  # camera twist to reach the target
            if k > 1:
                eJe = self.flange_jacobian()
                sigma_k = self._sigma_min(self._q)
            else:
                sigma_k = sigma
            qdot = self._joint_velocity(eJe, self._eVc @ xi, sigma_k)
            s_k, who_k = self._limit_scale(qdot, h)
            if s_k < 1.0 - 1e-9:
                qdot = qdot * s_k
                clipped = True
                who = who or self.joint_names[who_k]
            self._q = np.clip(self._q + qdot * h, self._bound_lo, self._bound_hi)
            self._set_q(self._q)
        if clipped and status is RobotStatus.OK:
            status = RobotStatus.JOINT_LIMIT
        self._trail.append(self.pose()[:3, 3])
        self._last = ArmStepReport(status, float(scale), sigma, who, n_sub)
        return status

    # ------------------------------------------------------------------ start pose
    def reset(self, wMc: np.ndarray) -> None:
        """Put the camera at ``wMc`` (4, 4) by inverse kinematics.

        pybullet's ``calculateInverseKinematics`` (limits, ranges, rest posture) gives a first
        guess, refined by damped Gauss-Newton on the exponential-map error and verified by
        forward kinematics: the camera must be within 0.5 mm and 0.05 degree of ``wMc``, with
        every joint inside its limits minus the margin. Otherwise ``ValueError`` (the pose and
        the residual named).
        """
        target = check_pose(wMc)
        best: tuple[float, float, np.ndarray] | None = None
        for seed in self._ik_seeds(target):
            q = self._refine(target, seed)
            err_t, err_r = pose_distance(self.pose(), target)
            if best is None or err_t + err_r * 0.01 < best[0] + best[1] * 0.01:
                best = (err_t, err_r, q)
            if err_t < 0.5e-3 and err_r < 0.05:
                break
        assert best is not None
        err_t, err_r, q = best
        self._q = q
        self._set_q(q)
        if not (err_t < 0.5e-3 and err_r < 0.05):
            vec = np.array2string(vector_from_pose(target), precision=4, separator=", ")
            raise ValueError(
                f"start pose out of the arm's reach: wMc = {vec} (tx ty tz tux tuy tuz); "
                f"inverse kinematics residual {err_t * 1e3:.1f} mm, {err_r:.2f} deg"
            )
        self._trail = [self.pose()[:3, 3]]
        self._last = ArmStepReport(RobotStatus.OK, 1.0, self._sigma_min(self._q), None, 0)

    def _ik_seeds(self, target: np.ndarray):
        """Joint seeds (n,): the rest posture under the target, then pybullet's IK from it."""
        # Seed 1: rest posture, joint 7 turned to the target's yaw, gantry under the target.
        q = self._rest.copy()
        self._set_q(q)
        wMc = self.pose()
        yaw = _yaw_about_z(invert_pose(wMc) @ target)
        q[-1] = np.clip(q[-1] + yaw, self._bound_lo[-1], self._bound_hi[-1])
        self._set_q(q)
        shift = target[:2, 3] - self.pose()[:2, 3]
        q[:2] = np.clip(q[:2] + shift, self._bound_lo[:2], self._bound_hi[:2])
        q = np.clip(q, self._bound_lo, self._bound_hi)
        yield q.copy()
        # Seed 2: pybullet's null-space IK from seed 1 (it starts from the current joints).
        self._set_q(q)
        ranges = self._bound_hi - self._bound_lo
        sol = pb.calculateInverseKinematics(
            self._body,
            self._cam,
            target[:3, 3].tolist(),
            quaternion_from_rotation(target[:3, :3]).tolist(),
            lowerLimits=self._bound_lo.tolist(),
            upperLimits=self._bound_hi.tolist(),
            jointRanges=ranges.tolist(),
            restPoses=q.tolist(),
            maxNumIterations=200,
            residualThreshold=1e-6,
            physicsClientId=self._cid,
        )
        yield np.clip(np.array(sol[: self._n]), self._bound_lo, self._bound_hi)

    def _refine(self, target: np.ndarray, q: np.ndarray, iters: int = 100) -> np.ndarray:
        """Damped Gauss-Newton from ``q`` toward the camera pose ``target``; returns the joints."""
        self._q = q.copy()
        self._set_q(self._q)
        for _ in range(iters):
            err = se3_log(invert_pose(self.pose()) @ target)  # camera-frame twist for unit time
            if np.linalg.norm(err[:3]) < 1e-7 and np.linalg.norm(err[3:]) < 1e-7:
                break
            eJe = self.flange_jacobian()
            sigma = self._sigma_min(self._q)
            far = np.linalg.norm(err[:3]) > 0.01 or np.linalg.norm(err[3:]) > 0.02
            step = self._joint_velocity(eJe, self._eVc @ err, sigma, posture=far)
            big = np.max(np.abs(step)) / 0.3  # at most 0.3 (m or rad) a Gauss-Newton step
            if big > 1.0:
                step /= big
            self._q = np.clip(self._q + step, self._bound_lo, self._bound_hi)
            self._set_q(self._q)
        return self._q.copy()


def _yaw_about_z(m: np.ndarray) -> float:
    """Rotation angle (rad) of the pose ``m`` about its own z axis (from its x axis)."""
    return float(math.atan2(m[1, 0], m[0, 0]))
