"""A serial arm's kinematics and gravity, loaded from its URDF into pinocchio.

Frames: ``B`` is FANUC World (the URDF frame ``base``, at the height of J2) and ``F`` is the
faceplate UT0 (the URDF frame ``tool0``, +z out of the flange). Joint values ``q`` are URDF
values in radians; see `engine.robot.joints` for the FANUC convention.
"""

from __future__ import annotations

from pathlib import Path

import eigenpy
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dgesdd

from engine.errors import ConfigError, RobotError
from engine.robot.urdf_check import ARM_JOINTS, check_urdf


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
        except Exception as exc:  # any failure of the parser means a malformed file
            raise ConfigError(f"{path}: pinocchio could not build the model ({exc})") from None
        names = [model.names[i] for i in range(1, model.njoints)]
        if names != list(ARM_JOINTS) or model.nq != 6:
            raise ConfigError(f"{path}: actuated joints are {names}, expected {list(ARM_JOINTS)}")
        self._set_model(model)
        # World B is fixed in the URDF root (base_link), offset to the height of J2.
        self.T_root_B = self._frame_in_root("base")
        self.T_B_root = np.linalg.inv(self.T_root_B)
        self.lower = model.lowerPositionLimit.copy()  # [rad]
        self.upper = model.upperPositionLimit.copy()  # [rad]
        self.velocity_limit = model.velocityLimit.copy()  # [rad/s]

    def _set_model(self, model: pin.Model) -> None:
        self.model = model
        self.data = model.createData()
        self.fid_tool0 = model.getFrameId("tool0")
        self.fid_base = model.getFrameId("base")
        self.link_fids = {name: model.getFrameId(name) for name in self.link_names()}
        self.link_index = {name: k for k, name in enumerate(self.link_fids)}
        self._pose_fids = [*self.link_fids.values(), self.fid_tool0]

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
        return self.T_B_root.dot(M.homogeneous)  # ndarray.dot: the cheapest 4x4 product

    def link_poses(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """(L + 1, 4, 4) poses ``T_B_link`` of the links with collision geometry, in the order
        of `link_names`, and last the faceplate ``T_B_F`` (one forward pass for both)."""
        pin.forwardKinematics(self.model, self.data, q)
        out = np.empty((len(self._pose_fids), 4, 4))
        for k, fid in enumerate(self._pose_fids):
            out[k] = pin.updateFramePlacement(self.model, self.data, fid).homogeneous
        return self.T_B_root @ out

    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """6x6 Jacobian of the faceplate: [linear; angular] velocity in World per joint rate."""
        return pin.computeFrameJacobian(
            self.model, self.data, q, self.fid_tool0, pin.LOCAL_WORLD_ALIGNED
        )

    def gravity(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Joint torques [N·m] that hold the arm against gravity at ``q``."""
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def ik(
        self,
        T_B_F: NDArray[np.float64],
        q0: NDArray[np.float64],
        *,
        tol: float = 1e-8,
        max_iter: int = 50,
    ) -> NDArray[np.float64]:
        """Joint values that put the faceplate at ``T_B_F``, by Newton iterations from ``q0``.

        From a nearby ``q0`` (one interpolation period away) it converges in one or two steps.
        ``tol`` bounds the norm of the residual [m and rad combined]: 1e-8 is 10 nm, far below
        a FANUC axis encoder's resolution (about 6 µrad, 2²⁰ counts a turn).

        Raises:
            IkFailure: No convergence within ``max_iter`` (out of reach or singular).
        """
        model, data, fid = self.model, self.data, self.fid_tool0
        target = self.T_root_B.dot(T_B_F)  # solve in the URDF root frame, as pinocchio does
        p_t, R_t = target[:3, 3], target[:3, :3]
        q = q0.copy()
        err = np.empty(6)
        for _ in range(max_iter):
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
            # The placement computeFrameJacobian left in data.oMf (the same product again:
            # cheaper than reading the frame vector), as one 4x4 array.
            M = pin.updateFramePlacement(model, data, fid).homogeneous
            err[:3] = p_t - M[:3, 3]
            err[3:] = pin.log3(R_t.dot(M[:3, :3].T))  # ndarray.dot: cheaper than @ here
            if err.dot(err) < tol * tol:
                return q
            # Eigen's LU through eigenpy (a pinocchio dependency): 1 µs against numpy's 10 µs.
            q += eigenpy.PartialPivLU(J).solve(err)
        raise IkFailure(f"inverse kinematics did not converge for target {T_B_F[:3, 3]} m")

    def singularity_measure(self, q: NDArray[np.float64]) -> float:
        """Smallest singular value of the faceplate Jacobian [m/rad and rad/rad mixed].

        Zero at a singularity; the arms' link lengths are of order 1 m, so mixing the linear
        and angular rows without scaling keeps both kinds of singularity visible.
        """
        # LAPACK directly: numpy's svd wrapper costs several times the 6x6 decomposition.
        _, s, _, info = dgesdd(self.jacobian(q), compute_uv=0)
        if info:
            raise RobotError(f"the Jacobian's SVD did not converge at q = {q.tolist()} rad")
        return float(s[-1])
