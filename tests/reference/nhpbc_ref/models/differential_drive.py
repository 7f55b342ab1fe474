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

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..checks import check_positive
from ..exceptions import ConfigurationError
from .model import Array, ReducedState
from .rolling import RollingModel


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
        c, s = np.cos(q[2]), np.sin(q[2])
        m13 = -(self._md * s + self._me * c)
        m23 = self._md * c - self._me * s
        return np.array(
            [[par.mass, 0.0, m13], [0.0, par.mass, m23], [m13, m23, par.inertia]],
            dtype=np.result_type(q, float),
        )

    def mass_matrix_jacobian(self, q: Array) -> Array:
        """∂M/∂q: only the θ column is non-zero."""
        c, s = np.cos(q[2]), np.sin(q[2])
        dm13 = -(self._md * c - self._me * s)
        dm23 = -(self._md * s + self._me * c)
        dM = np.zeros((3, 3, 3))
        dM[0, 2, 2] = dM[2, 0, 2] = dm13
        dM[1, 2, 2] = dM[2, 1, 2] = dm23
        return dM

    def _velocity_quadratic(self, q: Array, qdot: Array) -> Array:
        if self._constant_mass:
            return np.zeros(3)
        return super()._velocity_quadratic(q, qdot)

    def reduce(self, q: Array, p_t: Array) -> ReducedState:
        """The reduced model in closed form (docs/theory.md §11).

        M̃ = [[m, -m e], [-m e, I₀]] is constant, so ∂H̃/∂q = 0 at fixed p̃;
        Y = m d ω [[0, 1], [-1, 0]]; F̃ = [[1, 1], [b, -b]] / R_w. A test checks
        it against the generic construction of the base class.
        """
        par = self.parameters
        c, s = math.cos(q[2]), math.sin(q[2])
        m, md, me, inertia = par.mass, self._md, self._me, par.inertia
        det = m * inertia - me * me
        v = (inertia * p_t[0] + me * p_t[1]) / det
        w = (me * p_t[0] + m * p_t[1]) / det
        m13, m23 = -(md * s + me * c), md * c - me * s
        b, R = par.half_track, par.wheel_radius
        zero = np.zeros(3)
        return ReducedState(
            q=q,
            p_t=p_t,
            S=np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]]),
            M=np.array([[m, 0.0, m13], [0.0, m, m23], [m13, m23, inertia]]),
            M_t=np.array([[m, -me], [-me, inertia]]),
            F_t=np.array([[1.0 / R, 1.0 / R], [b / R, -b / R]]),
            nu=np.array([v, w]),
            qdot=np.array([c * v, s * v, w]),
            p=np.array([v * m * c + w * m13, v * m * s + w * m23, -v * me + w * inertia]),
            Y=np.array([[0.0, md * w], [-md * w, 0.0]]),
            dH_dq=zero,
            dV_dq=zero.copy(),
        )

    def input_matrix(self, q: Array) -> Array:
        """F(θ) = (1/R_w) [[cos θ, cos θ], [sin θ, sin θ], [b, -b]]."""
        par = self.parameters
        c, s = np.cos(q[2]), np.sin(q[2])
        b = par.half_track
        return np.array([[c, c], [s, s], [b, -b]]) / par.wheel_radius

    def describe(self) -> str:
        """Short description for summaries."""
        par = self.parameters
        return (
            f"differential_drive(m={par.mass}, I0={par.inertia}, d={par.com_offset}, "
            f"e={par.com_lateral_offset}, R_w={par.wheel_radius}, b={par.half_track})"
        )
