"""The true robot of the simulation: where the tool really is, as opposed to what the controller
believes. Geometric errors of every joint, mastering offsets and joint compliance under gravity.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from engine.cell.description import RobotErrors
from engine.robot.model import ArmModel


def add_payload(
    model: pin.Model, mass: float, com_F: NDArray[np.float64] | None = None
) -> pin.Model:
    """Add a payload of ``mass`` [kg] with its centre of mass at ``com_F`` (in F, the
    faceplate ``tool0``) to the last link of ``model``, in place; returns the model."""
    if mass > 0:
        com = np.zeros(3) if com_F is None else com_F
        M_6_F = model.frames[model.getFrameId("tool0")].placement  # F in link_6's frame
        payload = pin.Inertia.FromSphere(mass, 0.03)
        model.inertias[6] = model.inertias[6] + pin.Inertia(mass, M_6_F.act(com), payload.inertia)
    return model


class TrueArm:
    """The nominal arm with seeded errors drawn from the cell's error magnitudes.

    - Each joint placement (joint_1's is the robot's mounting on World) is moved by a random
      translation (σ = ``joint_origin``) and tilted by a random rotation (σ = ``joint_axis``).
    - Each joint reads zero at a random mastering offset (σ = ``joint_offset``).
    - Each joint's gear adds a transmission error, a function of the joint's angle: a once- and
      a twice-per-revolution harmonic (eccentricity and ellipticity of the gear and its output
      bearing) of a quarter of ``transmission`` each, with random phases, so that the
      peak-to-peak error stays within the catalogue's figure for the gear.
    - Each joint gives way by ``compliance[i] · τ_i(q)`` under the gravity torque of the arm and
      its payload (computed on the true model, pinocchio ``computeGeneralizedGravity``).

    Args:
        nominal: The controller's model (the URDF).
        errors: Magnitudes and seed.
        payload_mass: Mass carried at the faceplate [kg].
        payload_com_F: Its centre of mass in F [m].
    """

    def __init__(
        self,
        nominal: ArmModel,
        errors: RobotErrors,
        payload_mass: float = 0.0,
        payload_com_F: NDArray[np.float64] | None = None,
    ) -> None:
        rng = np.random.default_rng(errors.seed)
        model = pin.Model(nominal.model)
        for j in range(1, model.njoints):
            d_pos = rng.normal(0.0, errors.joint_origin, 3)
            d_rot = rng.normal(0.0, errors.joint_axis, 3)
            model.jointPlacements[j] = model.jointPlacements[j] * pin.SE3(pin.exp3(d_rot), d_pos)
        self.joint_offsets = rng.normal(0.0, errors.joint_offset, 6)  # [rad]
        add_payload(model, payload_mass, payload_com_F)
        self.compliance = errors.compliance.copy()  # [rad/(N·m)]
        # Drawn after the geometry so that the cell's geometric errors stay those of its seed.
        self.transmission_amplitude = errors.transmission / 4.0  # [rad] each harmonic
        self.transmission_phase = rng.uniform(0.0, 2 * np.pi, (2, 6))
        self.arm = nominal.with_model(model)

    def effective_q(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """The joint values the links really take when the motors are at ``q``."""
        q_eff = q + self.joint_offsets + self.transmission_error(q)
        if any(self.compliance.tolist()):
            # g(q) is the torque the motors apply to hold the arm; the links, behind an elastic
            # joint, give way by compliance · g in the opposite sense: they sag.
            q_eff = q_eff - self.compliance * self.arm.gravity(q_eff)
        return q_eff

    def transmission_error(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """The gears' transmission errors [rad] at URDF joint values ``q``."""
        a, ph = self.transmission_amplitude, self.transmission_phase
        if not any(a.tolist()):
            return np.zeros(6)
        out: NDArray[np.float64] = a * (np.sin(q + ph[0]) + np.sin(2.0 * q + ph[1]))
        return out

    def fk(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """True pose of the faceplate in World, ``T_B_F``, with the motors at ``q``."""
        return self.arm.fk(self.effective_q(q))

    def link_poses(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """(L + 1, 4, 4) true poses of the links, then the faceplate (`ArmModel.link_poses`)."""
        return self.arm.link_poses(self.effective_q(q))
