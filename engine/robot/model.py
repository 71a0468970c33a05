"""A serial arm's kinematics and gravity, loaded from its URDF into pinocchio.

Frames: ``B`` is FANUC World (the URDF frame ``base``, at the height of J2) and ``F`` is the
faceplate UT0 (the URDF frame ``tool0``, +z out of the flange). Joint values ``q`` are URDF
values in radians; see `engine.robot.joints` for the FANUC convention.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from engine.errors import ConfigError, RobotError
from engine.robot.urdf_check import ARM_JOINTS, Primitive, check_urdf


class IkFailure(RobotError):
    """Inverse kinematics did not converge (target out of reach or at a singularity)."""


class ArmModel:
    """Kinematics of one arm: forward kinematics, Jacobian, inverse kinematics, gravity.

    The pinocchio model can be replaced (``with_model``) so that the same code serves the
    controller's nominal model and the simulation's true, perturbed one.
    """

    def __init__(self, urdf_path: str | Path) -> None:
        path = Path(urdf_path)
        root, self.primitives = check_urdf(path)
        self.urdf_path = path
        self.name = root.get("name", path.stem)
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as exc:
            raise ConfigError(f"{path}: pinocchio could not build the model ({exc})") from None
        names = [model.names[i] for i in range(1, model.njoints)]
        if names != list(ARM_JOINTS) or model.nq != 6:
            raise ConfigError(f"{path}: actuated joints are {names}, expected {list(ARM_JOINTS)}")
        self._set_model(model)
        # World B is fixed in the URDF root (base_link), offset to the height of J2.
        T_root_B = self._frame_in_root("base")
        self.T_B_root = np.linalg.inv(T_root_B)
        self._M_B_root = pin.SE3(self.T_B_root[:3, :3], self.T_B_root[:3, 3])
        self.lower = model.lowerPositionLimit.copy()  # [rad]
        self.upper = model.upperPositionLimit.copy()  # [rad]
        self.velocity_limit = model.velocityLimit.copy()  # [rad/s]

    def _set_model(self, model: pin.Model) -> None:
        self.model = model
        self.data = model.createData()
        self.fid_tool0 = model.getFrameId("tool0")
        self.fid_base = model.getFrameId("base")
        self.link_fids = {name: model.getFrameId(name) for name in self.link_names()}

    def _frame_in_root(self, frame: str) -> NDArray[np.float64]:
        fid = self.model.getFrameId(frame)
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        return self.data.oMf[fid].homogeneous.copy()

    def link_names(self) -> list[str]:
        """Names of the links that carry collision primitives."""
        return sorted({p.link for p in self.primitives})

    def with_model(self, model: pin.Model) -> ArmModel:
        """A copy of this arm using another pinocchio model (same joints and frames)."""
        other = object.__new__(ArmModel)
        other.__dict__.update(self.__dict__)
        other._set_model(model)
        return other

    # -- kinematics -------------------------------------------------------------------------

    def check_q(self, q: ArrayLike) -> NDArray[np.float64]:
        """Return ``q`` as an array, refusing a wrong shape or a non-finite value."""
        arr = np.asarray(q, dtype=np.float64)
        if arr.shape != (6,):
            raise RobotError(f"joint vector must have 6 values, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise RobotError(f"joint vector must be finite, got {arr.tolist()}")
        return arr

    def fk(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pose of the faceplate in World, ``T_B_F`` (4x4), at URDF joint values ``q``."""
        pin.forwardKinematics(self.model, self.data, q)
        M = pin.updateFramePlacement(self.model, self.data, self.fid_tool0)
        return self.T_B_root @ M.homogeneous

    def link_poses(self, q: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """Poses ``T_B_link`` of every link with collision geometry."""
        pin.forwardKinematics(self.model, self.data, q)
        out = {}
        for name, fid in self.link_fids.items():
            out[name] = self.T_B_root @ pin.updateFramePlacement(self.model, self.data, fid).homogeneous
        return out

    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """6x6 Jacobian of the faceplate: [linear; angular] velocity in World per joint rate."""
        return pin.computeFrameJacobian(
            self.model, self.data, q, self.fid_tool0, pin.LOCAL_WORLD_ALIGNED
        )

    def gravity(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Joint torques [N·m] that hold the arm against gravity at ``q``."""
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def within_limits(self, q: NDArray[np.float64]) -> bool:
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def ik(
        self,
        T_B_F: NDArray[np.float64],
        q0: NDArray[np.float64],
        *,
        tol: float = 1e-10,
        max_iter: int = 60,
    ) -> NDArray[np.float64]:
        """Joint values that put the faceplate at ``T_B_F``, by damped Newton from ``q0``.

        Converges in one or two iterations from a nearby ``q0`` (an interpolation step).

        Raises:
            IkFailure: No convergence within ``max_iter`` (out of reach or singular).
        """
        target = pin.SE3(T_B_F[:3, :3], T_B_F[:3, 3])
        q = q0.copy()
        for _ in range(max_iter):
            pin.forwardKinematics(self.model, self.data, q)
            M = self._M_B_root * pin.updateFramePlacement(self.model, self.data, self.fid_tool0)
            dp = target.translation - M.translation
            dw = pin.log3(target.rotation @ M.rotation.T)
            err = np.concatenate([dp, dw])
            if err @ err < tol * tol:
                return q
            J = pin.computeFrameJacobian(
                self.model, self.data, q, self.fid_tool0, pin.LOCAL_WORLD_ALIGNED
            )
            # Damping only matters near singularities: 1e-8 keeps full Newton steps elsewhere.
            dq = np.linalg.solve(J.T @ J + 1e-10 * np.eye(6), J.T @ err)
            q += dq
        raise IkFailure(f"inverse kinematics did not converge for target {T_B_F[:3, 3]} m")

    def singularity_measure(self, q: NDArray[np.float64]) -> float:
        """Smallest singular value of the faceplate Jacobian [m/rad and rad/rad mixed].

        Zero at a singularity; the arms' link lengths are of order 1 m, so mixing the linear
        and angular rows without scaling keeps both kinds of singularity visible.
        """
        return float(np.linalg.svd(self.jacobian(q), compute_uv=False)[-1])


def primitive_world_poses(
    primitives: list[Primitive], link_poses: dict[str, NDArray[np.float64]]
) -> list[NDArray[np.float64]]:
    """World poses of the collision primitives given the link poses."""
    return [link_poses[p.link] @ p.T_link_geom for p in primitives]
