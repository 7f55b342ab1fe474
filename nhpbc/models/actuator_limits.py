r"""Actuator limits: the torque an actuator can give, and how fast it may turn.

The plant's input is what the actuators deliver, not what the law asks for:
every input τ_i is held inside a speed-dependent interval (docs/theory.md,
"Actuator limits"), applied by the simulator to every family at once,
written over leading batch axes:

- the effort limit τ̄_i: |τ_i| ≤ τ̄_i;
- the velocity limit ω̄_i on the actuator's speed y_i = (F̃ᵀ ν)_i (a wheel's
  or a joint's rate: F̃ᵀ ν is the plant's passive output, dH̃/dt = yᵀ τ): the
  torque *in the direction of motion* (motoring, y_i τ_i > 0) is derated
  linearly from τ̄_i at |y_i| = κ ω̄_i to 0 at ω̄_i, and beyond ω̄_i the
  actuator must brake, up to τ̄_i at (2 - κ) ω̄_i. Braking torque (against the
  motion) is only ever bounded by τ̄_i.

With ``h(x) = clip((1 - x) / (1 - κ), -1, 1)`` and ``x = |y_i| / ω̄_i``, the
interval is [-τ̄_i, τ̄_i h(x)] for y_i ≥ 0 and [-τ̄_i h(x), τ̄_i] for y_i < 0,
continuous in the state, and the applied input is the commanded one clipped
to it. Every change this makes to a motoring torque lowers y_i τ_i, so it
never adds energy (the passivity statement of docs/theory.md); only a
braking torque larger than τ̄_i, cut back to τ̄_i, dissipates less than the
law asked for.

A velocity limit is enforced through the torque, so it needs an effort limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..exceptions import ConfigurationError

Array = npt.NDArray[np.float64]

#: Default knee κ: the fraction of the velocity limit where derating starts.
KNEE = 0.9


@dataclass(frozen=True)
class ActuatorLimits:
    """Effort and velocity limits of one agent's m inputs.

    Attributes:
        effort: τ̄ [m], per input [N m or N]; inf: none.
        velocity: ω̄ [m], per input, on y = F̃ᵀ ν [rad/s or m/s]; inf: none.
        knee: κ in (0, 1): derating of the motoring torque starts at κ ω̄.
        source: where the numbers come from (for the summary), e.g. "urdf".
    """

    effort: Array
    velocity: Array
    knee: float = KNEE
    source: str = "yaml"

    def __post_init__(self) -> None:
        effort = np.asarray(self.effort, dtype=float).reshape(-1)
        velocity = np.asarray(self.velocity, dtype=float).reshape(-1)
        object.__setattr__(self, "effort", effort)
        object.__setattr__(self, "velocity", velocity)
        if effort.shape != velocity.shape:
            raise ConfigurationError(
                "limits", f"effort has {effort.size} entries and velocity {velocity.size}"
            )
        for name, values in (("effort", effort), ("velocity", velocity)):
            if np.any(np.isnan(values)) or np.any(values <= 0.0):
                raise ConfigurationError(
                    f"limits.{name}",
                    f"every limit must be positive, got {values.tolist()}",
                    "give positive numbers (leave the key out for no limit)",
                )
        if np.any(np.isfinite(velocity) & ~np.isfinite(effort)):
            raise ConfigurationError(
                "limits.velocity",
                "a velocity limit is enforced through the torque and needs an effort limit",
                "give limits.effort for the same inputs",
            )
        if not 0.0 < self.knee < 1.0:
            raise ConfigurationError(
                "limits.knee", f"must lie strictly between 0 and 1, got {self.knee}", "e.g. 0.9"
            )

    @property
    def size(self) -> int:
        """M, the number of inputs."""
        return int(self.effort.size)

    def summary(self) -> dict[str, object]:
        """The limits as JSON values (None: no limit)."""

        def listed(values: Array) -> list[float | None]:
            return [float(v) if np.isfinite(v) else None for v in values]

        return {
            "effort": listed(self.effort),
            "velocity": listed(self.velocity),
            "knee": self.knee,
            "source": self.source,
        }


class Saturated(NamedTuple):
    """What the actuators deliver, over the batch."""

    tau: Array  #: applied τ [..., m]
    bound: npt.NDArray[np.bool_]  #: some input of the member was changed [...]


def input_bounds(
    y: Array, effort: Array, velocity: Array, knee: float | Array = KNEE
) -> tuple[Array, Array]:
    """(lower, upper) bounds of τ [..., m] at actuator speeds ``y`` [..., m] (module docstring).

    ``effort`` and ``velocity`` broadcast against ``y`` (inf: no limit).
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        x = np.where(np.isfinite(velocity), np.abs(y) / velocity, 0.0)
    h = np.clip((1.0 - x) / (1.0 - knee), -1.0, 1.0)
    motoring = np.where(h == 1.0, effort, effort * h)  # inf stays inf without a velocity limit
    forward = y >= 0.0
    upper = np.where(forward, motoring, effort)
    lower = np.where(forward, -effort, -motoring)
    return lower, upper


def saturate(
    tau: Array, y: Array, effort: Array, velocity: Array, knee: float | Array = KNEE
) -> Saturated:
    """τ clipped to :func:`input_bounds` at speeds ``y``, and which members were changed."""
    lower, upper = input_bounds(y, effort, velocity, knee)
    applied = np.clip(tau, lower, upper)
    return Saturated(applied, np.any(applied != tau, axis=-1))
