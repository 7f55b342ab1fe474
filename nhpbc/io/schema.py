"""Scenario files: the YAML schema, checked by pydantic.

Unknown keys are errors everywhere. Shapes, definiteness and the PCD class
are checked when the scenario is built (:mod:`nhpbc.io.scenario`), where the
model sizes are known; every error names its YAML field.

Types are strict: a number is an integer or a float, never ``true`` or a
string, and an integer field refuses ``2.0``. The ranges that keep a run
finite (:mod:`nhpbc.io.limits`) are the fields' bounds here.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator

from . import limits

Number = float


_GainValue = float | list[float] | list[list[float]]


def _rectangular(value: _GainValue) -> _GainValue:
    if isinstance(value, list) and value and isinstance(value[0], list):
        lengths = sorted({len(row) for row in value})
        if len(lengths) > 1:
            raise ValueError(f"matrix rows have different lengths {lengths}; give equal rows")
    return value


#: A gain: a scalar (times I), a vector (the diagonal) or a full matrix.
Gain = Annotated[_GainValue, AfterValidator(_rectangular)]


class _Strict(BaseModel):
    # NaN and infinities are rejected everywhere: no field has a use for them.
    # Strict: YAML's true is not 1.0, "2" is not 2, 2.0 is not an integer.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


# -- models ------------------------------------------------------------------


class LimitsSpec(_Strict):
    """Actuator limits, one entry per input (a scalar: the same for every input).

    A key left out (null) takes the URDF's value where the model is built
    from URDF and declares it (``<limit effort velocity>`` of the actuated
    joints), and is no limit otherwise.
    """

    effort: float | list[float] | None = Field(
        None, description="|τ_i| ≤ effort_i [N m or N] (null: the URDF's, or none)"
    )
    velocity: float | list[float] | None = Field(
        None,
        description="limit on the actuator's rate (F̃ᵀν)_i [rad/s or m/s], enforced by "
        "derating the motoring torque (null: the URDF's, or none); needs an effort limit",
    )
    knee: float = Field(
        0.9, gt=0, lt=1, description="fraction of the velocity limit where derating starts"
    )


class _LimitedModel(_Strict):
    limits: LimitsSpec | bool = Field(
        True,
        description="actuator limits: true = the URDF's if it declares them (none otherwise), "
        "false = none (the law's τ applied as it is), or a mapping of effort/velocity",
    )


class DifferentialDriveSpec(_LimitedModel):
    """A differential-drive robot (docs/theory.md §3); inputs are wheel torques."""

    type: Literal["differential_drive"]
    mass: float = Field(1.0, description="total mass m [kg]")
    inertia: float = Field(1.0, description="yaw inertia about the axle midpoint I₀ [kg m²]")
    com_offset: float = Field(0.0, description="centre of mass ahead of the axle d [m]")
    com_lateral_offset: float = Field(
        0.0, description="centre of mass to the left of the axis e [m] (e ≠ 0 leaves the PCD class)"
    )
    wheel_radius: float = Field(0.05, description="wheel radius R_w [m]")
    half_track: float = Field(0.2, description="half the wheel separation b [m]")


class KnifeEdgeSpec(_LimitedModel):
    """A knife edge (docs/theory.md §3); inputs are the blade force and the steering torque."""

    type: Literal["knife_edge"]
    mass: float = Field(1.0, description="mass m [kg]")
    inertia: float = Field(1.0, description="yaw inertia J [kg m²]")


class WorldSpec(_Strict):
    """Placement of a robot's base in the world."""

    position: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0], min_length=3, max_length=3
    )
    yaw: float = Field(0.0, description="rotation about the world z axis [rad]")


class UrdfModelSpec(_LimitedModel):
    """A fully actuated fixed-base robot from URDF (Pinocchio)."""

    type: Literal["urdf"]
    urdf: str | None = Field(
        None, description="URDF file, relative to the scenario file (or give `robot`)"
    )
    robot: str | None = Field(None, description="example-robot-data name, e.g. ur5 or panda")
    locked_joints: dict[str, float] = Field(
        default_factory=dict, description="joints removed by model reduction, name: value"
    )
    armature: float | list[float] | None = Field(
        None, description="reflected rotor inertia per joint [kg m²] (URDF has no tag for it)"
    )
    world: WorldSpec = Field(default_factory=WorldSpec)


class CoordinateSplitSpec(_Strict):
    """Names of the planar coordinates of base_link: s (position) and r (yaw)."""

    s: list[str] = Field(default_factory=lambda: ["x", "y"], min_length=2, max_length=2)
    r: list[str] = Field(default_factory=lambda: ["theta"], min_length=1, max_length=1)


class DeclaredConstraintSpec(_Strict):
    """A PCD constraint A_s(r) as expressions in the r coordinate."""

    split: CoordinateSplitSpec = Field(default_factory=CoordinateSplitSpec)
    A_s: list[list[str | float]] = Field(
        description='A_s(r), 2 x 1, e.g. [["sin(theta)"], ["-cos(theta)"]]'
    )


class WheeledOverridesSpec(_Strict):
    """Numbers that replace what the URDF gives."""

    mass: float | None = Field(None, gt=0)
    inertia: float | None = Field(None, gt=0)
    com_offset: float | None = None
    com_lateral_offset: float | None = None
    wheel_radius: float | None = Field(None, gt=0)
    half_track: float | None = Field(None, gt=0)


class PvtolSpec(_LimitedModel):
    """The normalised PVTOL aircraft (THEORY §7); its URDF is for display only."""

    type: Literal["pvtol"]
    gravity: float = Field(9.81, gt=0)
    epsilon: float = Field(0.1, gt=0, description="coupling ε (scaled units)")


class CartPendulumSpec(_LimitedModel):
    """The feedback-linearised cart–pendulum (THEORY §10); urdf/cart_pendulum for display."""

    type: Literal["cart_pendulum"]
    length: float = Field(1.0, gt=0, description="pole length L [m]")
    gravity: float = Field(9.81, gt=0)


class PointMassSpec(_LimitedModel):
    """A point mass in R^dim with a force on every axis (a team leader)."""

    type: Literal["point_mass"]
    mass: float = Field(1.0, gt=0, description="mass [kg]")
    dim: int = Field(1, ge=1, le=limits.MAX_DIM, description="number of axes")


class UrdfWheeledSpec(_LimitedModel):
    """A wheeled base from URDF: inertia from Pinocchio, constraints declared here."""

    type: Literal["urdf_wheeled"]
    urdf: str = Field(
        description="URDF file (base_link at the axle midpoint), relative to the scenario"
    )
    wheels: list[str] = Field(
        default_factory=lambda: ["left_wheel_joint", "right_wheel_joint"],
        min_length=2,
        max_length=2,
        description="the driven wheel joints, left then right",
    )
    constraints: Literal["differential_drive", "knife_edge"] | DeclaredConstraintSpec = (
        "differential_drive"
    )
    actuation: Literal["differential", "force_torque"] = "differential"
    overrides: WheeledOverridesSpec = Field(default_factory=WheeledOverridesSpec)


ModelSpec = Annotated[
    DifferentialDriveSpec
    | KnifeEdgeSpec
    | UrdfModelSpec
    | UrdfWheeledSpec
    | PvtolSpec
    | CartPendulumSpec
    | PointMassSpec,
    Field(discriminator="type"),
]


# -- controllers ---------------------------------------------------------------


class GoalSpec(_Strict):
    """Goal configuration: s* and optionally r* (null = free)."""

    s: list[float] | None = Field(
        None, description="goal of the constrained coordinates s* (left out by team members)"
    )
    r: list[float] | None = Field(None, description="goal of the free coordinates r*; null = free")


class DampingMixin(_Strict):
    """Damping: K_v in input space, or B = F̃ K_v F̃ᵀ on the reduced velocities."""

    K_v: Gain | None = Field(None, description="damping K_v [m, m] in input space")
    reduced_damping: Gain | None = Field(
        None, description="damping B [n-k, n-k] on ∂H_d/∂p̃ (alternative to K_v)"
    )


class BranchSwitchSpec(_Strict):
    """Stopping criteria of branch 1 (paper s^d, ṡ^d)."""

    position_threshold: float = 0.01
    velocity_threshold: float = 0.01


class StallEscapeSpec(_Strict):
    """The re-aim remedy for the spurious equilibria of the paper's potential.

    Its stall test follows the run's tolerances unless set here: a rest
    counts as a stall when ‖ν‖ < ``velocity_threshold`` (default
    ``tolerances.rest_speed``) and ‖s - s*‖ > ``min_distance`` (default half
    of ``tolerances.position``, and never at or above it).
    """

    velocity_threshold: float | None = Field(
        None, gt=0, description="‖ν‖ below which the robot is at rest (null: tolerances.rest_speed)"
    )
    abeam_threshold: float = Field(
        0.05, gt=0, description="|cos| between heading and g below which the robot is abeam"
    )
    aligned_threshold: float = Field(0.999, description="|cos| above which re-aiming may end")
    rate_threshold: float = Field(
        0.05, gt=0, description="‖ṙ‖ below which re-aiming may end [rad/s]"
    )
    min_distance: float | None = Field(
        None,
        gt=0,
        description="‖s - s*‖ above which a rest is a stall [m] "
        "(null: half of tolerances.position; must be below it)",
    )
    weight: Gain = Field(1.0, description="Q_a of the re-aim potential [p, p]")


class PcdControllerSpec(DampingMixin):
    """The proposed law: IDA-PBC + PCD with the non-smooth potential (paper §4)."""

    type: Literal["pcd_ida_pbc"]
    goal: GoalSpec | None = Field(
        None, description="s* and r*; leave out in a team (the network potential replaces V_ds)"
    )
    Q_s: Gain = Field(1.0, description="weight of V_ds [n-p, n-p] (with a goal)")
    Q_r: Gain = Field(description="weight of the steering branch [k, k]")
    Q_r_goal: Gain | None = Field(
        None, description="weight of branch 2 [p, p]; required when goal.r is set"
    )
    M_ds: Gain | None = Field(None, description="desired inertia of ν_s (default M̃_s)")
    M_dr: Gain | None = Field(None, description="desired inertia of ṙ (default M_r)")
    J_s: Gain | None = None
    J_r: Gain | None = None
    switch: BranchSwitchSpec = Field(default_factory=BranchSwitchSpec)
    goal_force_limit: float | None = Field(
        None,
        gt=0,
        description="G [N]: V_ds becomes a pseudo-Huber potential (quadratic near the goal) "
        "whose force never exceeds G; needed by avoidance.reciprocal (unset: the quadratic V_ds)",
    )
    stall_escape: StallEscapeSpec | bool = Field(
        True,
        description="re-aim at a stall abeam of the goal (true: default settings; "
        "false: the paper's law as published)",
    )


class PbscSwitchingSpec(_Strict):
    """When PBSC moves to its next desired r."""

    velocity_threshold: float = 0.02
    gradient_threshold: float = 0.02
    dwell_time: float = 0.5


class PbscGoalSpec(_Strict):
    """PBSC stabilises s only."""

    s: list[float]


class PbscControllerSpec(DampingMixin):
    """PBSC baseline (reconstruction of Lee's switching rule)."""

    type: Literal["pbsc"]
    goal: PbscGoalSpec
    K_s: Gain = Field(description="weight of the navigation potential φ(s)")
    K_r: Gain = Field(description="stiffness of the PD law on r")
    r_sequence: list[list[float]] = Field(description="desired r values visited in turn")
    switching: PbscSwitchingSpec = Field(default_factory=PbscSwitchingSpec)


class ManipulatorGoalSpec(_Strict):
    """Joint-space goal ``q``, or task-space goal ``position`` of ``frame``."""

    q: list[float] | None = None
    frame: str | None = Field(
        None, description="frame of a position goal (and of the reported error)"
    )
    position: list[float] | None = Field(None, description="world position of `frame` [m]")


class ManipulatorControllerSpec(_Strict):
    """IDA-PBC of a fully actuated robot: gravity compensation, V_s, damping."""

    type: Literal["ida_pbc"]
    goal: ManipulatorGoalSpec = Field(
        default_factory=ManipulatorGoalSpec,
        description="joint or position goal; leave out in a team (the network moves the arm)",
    )
    K_p: Gain = Field(
        1.0, description="stiffness of V_s: [n, n] (joint goal) or [3, 3] (position goal)"
    )
    K_v: Gain = Field(description="damping on the joint velocities [n, n]")
    posture_weight: Gain | None = Field(
        None, description="weight of a joint-space posture term (default none)"
    )
    posture: list[float] | None = Field(None, description="posture q (default: initial q)")
    desired_inertia: Literal["plant"] | Gain = Field(
        "plant", description="M_d: 'plant' for M_d = M(q), or a constant matrix"
    )


class SingularityPushSpec(_Strict):
    """The MATLAB code's singularity push of the r-passivity law (theory §9.8)."""

    threshold: float = Field(
        description="manipulability √det(ΨᵀΨ) below which the push starts [m²]"
    )
    gain: float = Field(5.0, description="push along the manipulability gradient [m/s²]")


class RPassiveControllerSpec(_Strict):
    """r-passivity team law of a fully actuated arm (de Groot et al. 2023; theory §9.8)."""

    type: Literal["r_passive"]
    lambda_: float = Field(
        1.0,
        alias="lambda",
        description="λ > 0 of the exchanged output r = ż + λ z [1/s]",
    )
    gamma: float = Field(3.0, description="γ > 0: damping of ż in ṙ = τ_c − γ ż [1/s]")
    kappa: float = Field(1.0, description="κ > 0: rate of the null-space flow [1/s]")
    posture_weight: Gain | None = Field(
        None, description="K_s [n, n] ⪰ 0 of the null-space potential (default none)"
    )
    posture: list[float] | None = Field(None, description="q_s of the null-space potential")
    singularity_push: SingularityPushSpec | None = Field(
        None, description="bend τ_c away from singular arm configurations (not passive)"
    )


class PvtolGoalSpec(_Strict):
    """Hover point z* (z = (x, y) at θ = 0)."""

    z: list[float] = Field(min_length=2, max_length=2)


class CartPendulumGoalSpec(_Strict):
    """Goal z* of the scalar cooperative variable."""

    z: list[float] = Field(min_length=1, max_length=1)


class PvtolControllerSpec(_Strict):
    """Total-energy-shaping IDA-PBC of the PVTOL (Acosta et al. 2005)."""

    type: Literal["pvtol_ida_pbc"]
    goal: PvtolGoalSpec | None = Field(
        None, description="hover point z*; leave out in a team (the graph acts on z)"
    )
    K_z: Gain = Field(0.0, description="stiffness on the cooperative variable z [2, 2]")
    K_d: Gain = Field(description="damping on ż [2, 2]")
    k1: float = Field(2.0, gt=0)
    k2: float | None = Field(None, gt=0, description="default 1/(1.5 ε)")
    k3: float | None = Field(None, gt=0, description="default 5.1 k1 ε")
    K_v: Gain = Field(0.0, description="input-space damping K_v ⪰ 0 [2, 2]")


class CartPendulumControllerSpec(_Strict):
    """Energy-shaping IDA-PBC of the cart–pendulum (Acosta et al. 2005)."""

    type: Literal["cart_pendulum_ida_pbc"]
    goal: CartPendulumGoalSpec | None = Field(
        None, description="z*; leave out in a team (the graph acts on z)"
    )
    K_z: Gain = Field(0.0, description="stiffness on z [1, 1] (with a goal)")
    K_v: Gain = Field(0.08, description="input-space damping K_v ⪰ 0")
    K_d: Gain = Field(0.0, description="damping on ż ⪰ 0")
    k: float = Field(0.05, gt=0)
    m22: float = Field(0.01, gt=0)


class PassiveControllerSpec(_Strict):
    """IDA-PBC with M_d = M and V_d = 0: a damped body that only the network moves."""

    type: Literal["passive"]
    K_v: Gain = Field(description="damping K_v [m, m]")


ControllerSpec = Annotated[
    PassiveControllerSpec
    | PcdControllerSpec
    | PbscControllerSpec
    | ManipulatorControllerSpec
    | RPassiveControllerSpec
    | PvtolControllerSpec
    | CartPendulumControllerSpec,
    Field(discriminator="type"),
]


# -- agents and scenario -------------------------------------------------------


class InitialSpec(_Strict):
    """Initial state: configuration and reduced velocities (default zero)."""

    q: list[float]
    nu: list[float] | None = None


class CooperativeSpec(_Strict):
    """A team agent's cooperative variable, where its model does not define one."""

    frame: str | None = Field(None, description="URDF arm: the frame whose world position is z")
    components: list[int] = Field(
        default_factory=lambda: [0, 1, 2], description="which of x, y, z (0, 1, 2) form z"
    )
    point: list[float] | None = Field(
        None, description="wheeled robot: the point (0, 0, h) above the axle midpoint [m]"
    )


class AgentSpec(_Strict):
    """One robot of the scenario."""

    name: str = Field(min_length=1)
    model: ModelSpec
    initial: InitialSpec
    controller: ControllerSpec
    cooperative: CooperativeSpec | None = None

    @field_validator("name")
    @classmethod
    def _name_is_a_key(cls, value: str) -> str:
        return limits.check_name(value)


class IntegratorSpec(_Strict):
    """Continuous-mode integrator (scipy solve_ivp)."""

    method: Literal["RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"] = "DOP853"
    rtol: float = Field(1e-9, ge=limits.MIN_RTOL, le=1.0, description="relative tolerance")
    atol: float = Field(1e-11, ge=limits.MIN_ATOL, le=1.0, description="absolute tolerance")
    substeps: int = Field(
        1, ge=1, le=limits.MAX_SUBSTEPS, description="RK4 steps per sample period in sampled mode"
    )
    wall_clock_limit: float | None = Field(
        None,
        gt=0,
        le=limits.MAX_WALL_CLOCK,
        description="stop the run after this much wall-clock time [s]: it ends unfinished, "
        "with the reason (null: no limit)",
    )
    batch: Literal["auto", "always", "never"] = Field(
        "auto",
        description="step agents of one batchable model and law as one group "
        "(auto: groups of 2 or more; always: also a lone agent; never: every agent alone); "
        "results agree to round-off",
    )


class TolerancesSpec(_Strict):
    """What counts as converged."""

    position: float = Field(0.01, gt=0, description="final ‖s - s*‖ for converged [m]")
    orientation: float = Field(0.01, gt=0, description="final |r - r*| for converged [rad]")
    settle_position: float = Field(0.05, gt=0, description="band of the settling time [m]")
    rest_speed: float = Field(
        1e-3, gt=0, description="‖ṡ‖ [m/s] and ‖ṙ‖ [rad/s] below which a robot is at rest"
    )
    edge: float = Field(
        0.01, gt=0, description="final edge and leader error for consensus, and its settling band"
    )


_DELAY = (
    "delay [s]: a number (constant), {uniform: [lo, hi]} (independent per message) or "
    "{random_walk: {start, step, min, max}}"
)
_LOSS = (
    "loss: a probability per message in [0, 1), or {burst: {p_enter, p_leave}} (Gilbert–Elliott)"
)


class LinkNetworkSpec(_Strict):
    """Settings of one direction of an edge (overrides the edge's and the section's)."""

    rate: float | None = Field(None, description="send rate [Hz]")
    delay: float | dict[str, Any] | None = Field(None, description=_DELAY)
    loss: float | dict[str, Any] | None = Field(None, description=_LOSS)
    impedance: float | None = Field(None, description="wave impedance b of the scattering channel")
    timeout: float | None = Field(None, description="silence after which the edge is dropped [s]")


class EdgeNetworkSpec(LinkNetworkSpec):
    """An edge's network settings; ``tail_to_head`` / ``head_to_tail`` for one direction."""

    channel: Literal["direct", "scattering"] | None = Field(None, description="channel of the edge")
    tail_to_head: LinkNetworkSpec | None = None
    head_to_tail: LinkNetworkSpec | None = None


class AgentFailureSpec(_Strict):
    """An agent's radio fails: it sends and receives nothing from ``at`` on."""

    agent: str
    at: float = Field(description="time of the failure [s]")


class EdgeFailureSpec(_Strict):
    """An edge loses every message sent in [at, until) (both directions)."""

    edge: list[str] = Field(description="[A, B]: the edge's two agents")
    at: float = Field(description="start of the outage [s]")
    until: float | None = Field(None, description="end of the outage [s] (null: never)")


class NetworkSpec(_Strict):
    """Delays, loss, failures and the channel between team agents (docs/teams.md)."""

    rate: float | None = Field(None, description="send rate [Hz] (default: the control rate)")
    delay: float | dict[str, Any] = Field(0.0, description=_DELAY)
    loss: float | dict[str, Any] = Field(0.0, description=_LOSS)
    channel: Literal["direct", "scattering"] = Field(
        "direct",
        description="direct: the receiver holds the newest z; scattering: wave variables",
    )
    impedance: float = Field(1.0, description="wave impedance b > 0 of the scattering channel")
    failures: list[AgentFailureSpec | EdgeFailureSpec] = Field(default_factory=list)
    timeout: float | None = Field(
        1.0, description="silence after which a receiver drops the edge [s] (null: never)"
    )
    seed: int = Field(0, description="seed of every random draw of the network")


class EdgeSpec(_Strict):
    """An undirected edge: z_head - z_tail → offset, with weight W."""

    tail: str
    head: str
    weight: Gain = Field(1.0, description="W [ℓ, ℓ] (scalar = multiple of I)")
    offset: float | list[float] = Field(0.0, description="r [ℓ] (scalar = same on every axis)")
    network: EdgeNetworkSpec | None = Field(
        None, description="this edge's network settings (override the network section)"
    )


class TopologySpec(_Strict):
    """A named topology over agents, all edges with one weight and offset."""

    kind: Literal["line", "ring", "complete", "pairs"]
    agents: list[str] = Field(min_length=2)
    weight: Gain = 1.0
    offset: float | list[float] = 0.0


class LeaderSpec(_Strict):
    """An agent pulled to a target z*."""

    agent: str
    gain: Gain
    target: float | list[float]


class GraphSpec(_Strict):
    """The communication graph of a team (explicit edges and/or topologies)."""

    edges: list[EdgeSpec] = Field(default_factory=list)
    topologies: list[TopologySpec] = Field(default_factory=list)
    leaders: list[LeaderSpec] = Field(default_factory=list)
    K_d: dict[str, Gain] = Field(
        default_factory=dict, description="per agent: damping on ż (agent name: gain)"
    )
    require_connected: bool = Field(
        True, description="refuse a disconnected graph (false: separate groups, e.g. pairs)"
    )
    wheeled_law: Literal["one_hop", "neighbours_frozen"] = Field(
        "one_hop",
        description=(
            "team law of wheeled members: one_hop (each sends its steering vector with z; "
            "Σ H_d + V_c never rises) or neighbours_frozen (the earlier law, not passive)"
        ),
    )


class VelocityDependentSpec(_Strict):
    """The velocity-dependent APF: the influence grows with the approach speed."""

    max_deceleration: float = Field(
        gt=0, description="a_max [m/s²]: ρ₀ grows by v²/(2 a_max) at approach speed v"
    )


class GeometrySpec(_Strict):
    """Collision geometry for a model without a URDF of its own (e.g. the PVTOL)."""

    urdf: str = Field(description="URDF whose joints are the model's coordinates")
    joints: list[str] = Field(
        min_length=1, description="the URDF joint of each model coordinate, in the order of q"
    )


class AvoidanceAgentSpec(_Strict):
    """Per-agent overrides of the avoidance section."""

    geometry: GeometrySpec | None = Field(
        None, description="collision geometry from a URDF driven by the model's q (built-in models)"
    )
    gain: float | None = Field(None, gt=0, description="η of this agent [J·m²]")
    influence_distance: float | None = Field(None, gt=0, description="ρ₀ of this agent [m]")
    velocity_dependent: VelocityDependentSpec | None = None
    react: bool = Field(
        True, description="false: the agent is an obstacle for the others but does not react"
    )
    gyroscopic: float | None = Field(None, ge=0, description="γ of this agent [N·s/m]")


class CirculationSpec(_Strict):
    """The circulation force of wheeled agents and its energy tank (docs/theory.md §10.8)."""

    gain: float = Field(
        gt=0,
        description="κ: the force is κ times the saturated repulsion, turned 90° to the left "
        "(the robot passes the other on the right)",
    )
    tank: float = Field(
        gt=0,
        description="T₀ [J]: the energy the force may inject into each robot (refilled, up to "
        "T₀, by the energy it takes out)",
    )


class ReciprocalSpec(_Strict):
    """The reciprocal-velocity-obstacle reference of wheeled agents (docs/theory.md §10.11)."""

    tank: float = Field(
        gt=0,
        description="T₀ [J]: the energy the shaping force may inject into each robot (refilled, "
        "up to T₀, by the energy it takes out)",
    )
    time_horizon: float = Field(
        2.0, gt=0, description="τ [s]: velocities that collide within τ are excluded"
    )
    neighbour_distance: float = Field(
        3.0, gt=0, description="sensing range of the construction [m] (axle to axle)"
    )
    neighbours: int = Field(10, ge=1, le=64, description="the most neighbours a robot considers")
    tie_break: float = Field(
        0.2,
        ge=0,
        le=1.5708,
        description="β [rad]: a robot whose preferred velocity is excluded aims β to the right of "
        "it (breaks exactly symmetric jams)",
    )
    inflation: float = Field(
        0.0, ge=0, description="added to each robot's disc radius (footprint + half the margin) [m]"
    )


class AvoidanceSpec(_Strict):
    """Artificial potential fields on the distances between the agents' URDF geometry."""

    enabled: bool = Field(
        True, description="false: distances are monitored and reported, but nobody reacts"
    )
    backend: Literal["coal", "fcl"] = Field(
        "coal", description="distance library: coal (default, faster) or python-fcl"
    )
    gain: float = Field(0.05, gt=0, description="η of Khatib's field [J·m²]")
    influence_distance: float = Field(0.5, gt=0, description="ρ₀: no force beyond it [m]")
    safety_margin: float = Field(
        0.0, ge=0, description="a distance below this fails the run's safety check [m]"
    )
    velocity_dependent: VelocityDependentSpec | None = Field(
        None, description="grow the influence with the approach speed (not strictly passive)"
    )
    gyroscopic: float = Field(
        0.0,
        ge=0,
        description="γ [N·s/m] of a skew (power-neutral) coupling of forward speed and turn rate "
        "in others' fields, wheeled agents only: breaks head-on deadlocks, keeps passivity",
    )
    report_distance: float | None = Field(
        None,
        ge=0,
        description="the logs measure distances this far beyond the influence distance [m] "
        "(default: the influence distance; 0 for teams of more than 100 agents, where that "
        "would cost more than the control), so the closest approach is known even when no field "
        "acted",
    )
    steering_force: float | None = Field(
        None,
        gt=0,
        description="wheeled agents: the largest repulsion [N] their steering term sees (the "
        "field is continued linearly below the distance where it is reached); default 4 η/ρ₀³",
    )
    steering_rotation: float = Field(
        0.0,
        ge=-3.1416,
        le=3.1416,
        description="wheeled agents: the repulsion the steering term sees is rotated by this "
        "angle [rad] (keep-right rule; 0 = pure APF); the storage function is kept",
    )
    steering_limit: float | Literal["auto"] | None = Field(
        None,
        description="wheeled agents: the steering term aligns with g = ∂(V_ds + U_s)/∂s "
        "saturated at this norm [N], so that its stiffness Q_r |g|² stays bounded where the "
        "summed repulsion of many robots is large; 'auto' derives it from the heading inertia "
        "and the control period, 0.2 √(M_dr/Q_r)/T (needs control_rate); unset: not saturated. "
        "The storage function is kept",
    )
    circulation: CirculationSpec | None = Field(
        None,
        description="wheeled agents: a push along the saturated repulsion turned 90° (pass "
        "on the right), paid from an energy tank per agent so that H_d + tank does not rise "
        "(sampled runs only); frees robots that the fields hold in balance, but can push robots "
        "into each other when the field is weak against it (docs/known_limits.md)",
    )
    reciprocal: ReciprocalSpec | None = Field(
        None,
        description="wheeled agents with a goal: the goal force is turned toward an ORCA safe "
        "velocity among the others (a shaped reference inside IDA-PBC), paid from an energy tank "
        "per agent so that H_d + tank does not rise (sampled runs only)",
    )
    exclude: list[list[str]] = Field(
        default_factory=list,
        description="pairs of agent names never sensed (docking partners: contact is the goal)",
    )
    agents: dict[str, AvoidanceAgentSpec] = Field(
        default_factory=dict, description="per-agent overrides, by agent name"
    )


class ScenarioSpec(_Strict):
    """A scenario file."""

    name: str = Field(min_length=1)
    description: str = ""
    duration: float = Field(gt=0, le=limits.MAX_DURATION, description="simulated time [s]")
    control_rate: float | None = Field(
        None,
        gt=0,
        le=limits.MAX_RATE,
        description="sample rate of the ZOH controller [Hz]; null = continuous",
    )
    log_rate: float | None = Field(
        None,
        gt=0,
        le=limits.MAX_RATE,
        description="rate of logged samples [Hz] (default: the control rate, 100 Hz in "
        "continuous mode; 30 Hz for teams of more than 100 agents)",
    )
    integrator: IntegratorSpec = Field(default_factory=IntegratorSpec)
    tolerances: TolerancesSpec = Field(default_factory=TolerancesSpec)
    agents: list[AgentSpec] = Field(min_length=1)
    graph: GraphSpec | None = Field(None, description="communication graph of a team")
    avoidance: AvoidanceSpec | None = Field(
        None, description="inter-agent collision avoidance (APF on FCL distances)"
    )
    network: NetworkSpec | None = Field(
        None,
        description="delays, loss and failures between team agents (sampled runs); "
        "nhpbc launch reads its timeout",
    )

    @field_validator("name")
    @classmethod
    def _safe_name(cls, value: str) -> str:
        return limits.check_name(value)
