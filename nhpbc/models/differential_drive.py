r"""Differential-drive wheeled robot (docs/theory.md §3).

``q = (x, y, θ)`` with ``(x, y)`` the midpoint of the wheel axle; the robot
cannot slide sideways: ``ẋ sin θ - ẏ cos θ = 0``. The centre of mass sits at
``(d, e)`` in the body frame (``d`` ahead of the axle, ``e`` to the left).
Inputs are the right and left wheel torques.

With ``e = 0`` (the usual symmetric robot) the model is in the PCD class for
any ``d``: ``s = (x, y)``, ``r = θ``, ``A_s = (sin θ, -cos θ)``,
``D_s = (cos θ, sin θ)``. A lateral offset ``e ≠ 0`` gives
``M_sr^T D_s = -m e ≠ 0`` and takes the robot out of the class; the plant
is still simulated exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..checks import check_positive
from ..exceptions import ConfigurationError
from ..linalg import matrix
from .model import Array, ReducedState
from .rolling import RollingModel, rolling_reduce


@dataclass(frozen=True)
class DifferentialDriveParameters:
    """Physical parameters of a differential-drive robot.

    Attributes:
        mass: total mass m [kg].
        inertia: yaw inertia about the axle midpoint I₀ [kg m²].
        com_offset: centre-of-mass offset d ahead of the axle [m].
        com_lateral_offset: centre-of-mass offset e to the left [m].
        wheel_radius: wheel radius R_w [m].
        half_track: half the distance between the wheels b [m].
    """

    mass: float = 1.0
    inertia: float = 1.0
    com_offset: float = 0.0
    com_lateral_offset: float = 0.0
    wheel_radius: float = 0.05
    half_track: float = 0.2

    def __post_init__(self) -> None:
        check_positive(self.mass, "mass")
        check_positive(self.inertia, "inertia")
        check_positive(self.wheel_radius, "wheel_radius")
        check_positive(self.half_track, "half_track")
        # I₀ must exceed the parallel-axis part m (d² + e²): the inertia about
        # the centre of mass cannot be negative.
        parallel = self.mass * (self.com_offset**2 + self.com_lateral_offset**2)
        if self.inertia <= parallel:
            raise ConfigurationError(
                "inertia",
                f"inertia about the axle {self.inertia} must exceed m (d² + e²) = {parallel:.4g}",
                "increase the inertia or reduce the centre-of-mass offset",
            )


class DifferentialDriveModel(RollingModel):
    """Differential-drive robot (see module docstring)."""

    m = 2
    input_names = ("tau_right", "tau_left")

    def __init__(self, parameters: DifferentialDriveParameters | None = None) -> None:
        """Build the model.

        Args:
            parameters: physical parameters; defaults to m = I₀ = 1, d = 0.
        """
        self.parameters = parameters or DifferentialDriveParameters()
        par = self.parameters
        self._md = par.mass * par.com_offset
        self._me = par.mass * par.com_lateral_offset
        self._constant_mass = self._md == 0.0 and self._me == 0.0

    def pcd_signature(self) -> str:
        """The physical parameters (they fix A and M)."""
        return repr(self.parameters)

    def mass_matrix(self, q: npt.NDArray) -> npt.NDArray:
        """M(θ) for a centre of mass at (d, e) in the body frame."""
        par = self.parameters
        theta = q[..., 2]
        c, s = np.cos(theta), np.sin(theta)
        m13, m23 = -(self._md * s + self._me * c), self._md * c - self._me * s
        if np.iscomplexobj(q):  # complex-step derivatives
            M = np.zeros(theta.shape + (3, 3), dtype=complex)
            M[..., 0, 0] = M[..., 1, 1] = par.mass
            M[..., 2, 2] = par.inertia
            M[..., 0, 2] = M[..., 2, 0] = m13
            M[..., 1, 2] = M[..., 2, 1] = m23
            return M
        m = par.mass
        return matrix([[m, 0.0, m13], [0.0, m, m23], [m13, m23, par.inertia]])

    def mass_matrix_jacobian(self, q: Array) -> Array:
        """∂M/∂q: only the θ column is non-zero."""
        theta = q[..., 2]
        c, s = np.cos(theta), np.sin(theta)
        dM = np.zeros(theta.shape + (3, 3, 3))
        dM[..., 0, 2, 2] = dM[..., 2, 0, 2] = -(self._md * c - self._me * s)
        dM[..., 1, 2, 2] = dM[..., 2, 1, 2] = -(self._md * s + self._me * c)
        return dM

    def _velocity_quadratic(self, q: Array, qdot: Array) -> Array:
        if self._constant_mass:
            return np.zeros(qdot.shape)
        return super()._velocity_quadratic(q, qdot)

    def reduce(self, q: Array, p_t: Array) -> ReducedState:
        """The reduced model in closed form (:func:`~nhpbc.models.rolling.rolling_reduce`)."""
        par = self.parameters
        b, R = par.half_track, par.wheel_radius
        return rolling_reduce(
            q, p_t, par.mass, self._md, self._me, par.inertia, [[1.0 / R, 1.0 / R], [b / R, -b / R]]
        )

    def input_matrix(self, q: Array) -> Array:
        """F(θ) = (1/R_w) [[cos θ, cos θ], [sin θ, sin θ], [b, -b]]."""
        par = self.parameters
        theta = q[..., 2]
        c, s = np.cos(theta), np.sin(theta)
        F = np.empty(theta.shape + (3, 2), dtype=np.result_type(q, float))
        F[..., 0, 0] = F[..., 0, 1] = c / par.wheel_radius
        F[..., 1, 0] = F[..., 1, 1] = s / par.wheel_radius
        F[..., 2, 0] = par.half_track / par.wheel_radius
        F[..., 2, 1] = -par.half_track / par.wheel_radius
        return F

    def describe(self) -> str:
        """Short description for summaries."""
        par = self.parameters
        return (
            f"differential_drive(m={par.mass}, I0={par.inertia}, d={par.com_offset}, "
            f"e={par.com_lateral_offset}, R_w={par.wheel_radius}, b={par.half_track})"
        )
