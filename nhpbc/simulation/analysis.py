"""Honest outcomes: what a run achieved, agent by agent.

Status of an agent with a goal:

- ``converged``: final ‖s - s*‖ ≤ position tolerance (and |r - r*| ≤
  orientation tolerance when the goal fixes r). A converged robot may still
  be moving (PBSC keeps switching its heading at the goal): ``at_rest`` and
  ``final_speed`` say so;
- ``stalled``: not converged and at rest at the end (‖ṡ‖ and ‖ṙ‖ both
  below the rest speed). For the paper's potential this is typically a spurious
  equilibrium of docs/theory.md §6.1; the summary says where it stopped and how the
  free directions sit relative to the goal;
- ``unfinished``: not converged and still moving when the horizon ends;
- ``diverged``: the state blew up or the integrator failed;
- ``no_goal``: the controller has no goal configuration.

With avoidance (or distance monitoring) two more, which take precedence:

- ``collided``: the distance between this agent's geometry and another's
  dropped below zero at some true trajectory point (the run fails);
- ``deadlock``: the agent is at rest short of its goal (or, in a team
  without consensus, at rest) while another agent's repulsive field holds it:
  two fields balance. It is reported, never counted as converged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..linalg import mtv
from .result import AgentLog, SimulationResult
from .simulator import Agent

Array = npt.NDArray[np.float64]

STATUSES = ("converged", "stalled", "unfinished", "diverged", "no_goal", "collided", "deadlock")


@dataclass(frozen=True)
class Tolerances:
    """What counts as converged, settled and at rest."""

    position: float = 0.01
    orientation: float = 0.01
    settle_position: float = 0.05
    settle_joint: float = 0.05  #: band of the settling time for joint-space goals [rad]
    rest_speed: float = 1e-3  #: on ‖ṡ‖ [m/s] and on ‖ṙ‖ [rad/s]
    edge: float = 0.01  #: final ‖z_h - z_t - r‖ for consensus, and its settling band


def _goal(agent: Agent) -> tuple[Array | None, Array | None]:
    controller = agent.controller
    return getattr(controller, "goal_s", None), getattr(controller, "goal_r", None)


def max_rise_within_segments(values: Array, segments: npt.NDArray[np.int64]) -> float:
    """Largest increase of ``values`` between two samples of the same segment."""
    rise = 0.0
    for segment in np.unique(segments):
        part = values[segments == segment]
        part = part[np.isfinite(part)]
        if part.size < 2:
            continue
        running_min = np.minimum.accumulate(part)
        rise = max(rise, float(np.max(part - running_min)))
    return rise


def first_time_inside(t: Array, error: Array, band: float) -> float | None:
    """First time after which ``error`` stays ≤ ``band``; None if it never does."""
    outside = np.flatnonzero(error > band)
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    return float(t[last + 1]) if last + 1 < t.size else None


def summarize_agent(
    agent: Agent, log: AgentLog, result: SimulationResult, tolerances: Tolerances
) -> dict[str, Any]:
    """Summary entry of one agent (see module docstring for the status)."""
    model = agent.model
    goal_s, _ = _goal(agent)
    n_s = getattr(model, "n_s", model.n)
    t = result.t
    final_q = log.q[-1]
    entry: dict[str, Any] = {
        "model": model.describe(),
        "controller": agent.controller.describe(),
        "final_q": final_q.tolist(),
        "final_nu": log.nu[-1].tolist(),
    }
    # Speeds of the last sample: ‖ṡ‖ [m/s] and ‖ṙ‖ [rad/s] (q̇ = S ν).
    qdot = model.velocity_basis(final_q) @ log.nu[-1]
    translation_speed = float(np.linalg.norm(qdot[:n_s]))
    rotation_speed = float(np.linalg.norm(qdot[n_s:])) if n_s < model.n else 0.0
    at_rest = max(translation_speed, rotation_speed) <= tolerances.rest_speed
    entry["final_speed"] = {"s": translation_speed, "r": rotation_speed}
    entry["at_rest"] = at_rest
    errors = [agent.controller.compute_goal_error(q) for q in log.q]
    has_goal = errors[0] is not None
    final = errors[-1]
    for key in ("position", "orientation", "joint"):
        value = getattr(final, key) if final is not None else None
        entry[f"{key}_error"] = value
    settle_series: Array | None = None
    band = tolerances.settle_position
    if final is not None and final.position is not None:
        settle_series = np.array([e.position for e in errors if e is not None], dtype=np.float64)
    elif final is not None and final.joint is not None:
        settle_series = np.array([e.joint for e in errors if e is not None], dtype=np.float64)
        band = tolerances.settle_joint
    entry["settling_time"] = (
        first_time_inside(t, settle_series, band) if settle_series is not None else None
    )
    entry["overshoot"] = None
    if goal_s is not None:
        start = log.q[0, :n_s]
        entry["overshoot"] = [
            float(
                max(
                    0.0,
                    (np.max(log.q[:, i]) - goal_s[i])
                    if start[i] <= goal_s[i]
                    else (goal_s[i] - np.min(log.q[:, i])),
                )
            )
            for i in range(n_s)
        ]
    switches = [event for event in result.events if event.agent == agent.name]
    entry["switch_time"] = switches[0].time if switches else None
    entry["switches"] = [
        {"time": e.time, "guard": e.guard, "from": e.branch_before, "to": e.branch_after}
        for e in switches
    ]
    entry["final_branch"] = int(log.branch[-1])
    entry["max_abs_tau"] = float(np.max(np.abs(log.tau)))
    entry["tau_total_variation"] = np.sum(np.abs(np.diff(log.tau, axis=0)), axis=0).tolist()
    finite_hd = np.isfinite(log.H_d)
    entry["Hd_initial"] = float(log.H_d[0]) if finite_hd[0] else None
    entry["Hd_max_increase"] = (
        max_rise_within_segments(log.H_d, log.segment) if finite_hd.any() else None
    )
    if agent.limits is not None and log.saturated is not None:
        entry["actuator_limits"] = _limits_summary(agent, log, t)
    entry["constraint_residual_max"] = float(np.max(log.constraint_residual))
    finite_matching = log.matching_residual[np.isfinite(log.matching_residual)]
    entry["matching_residual_max"] = (
        float(np.max(finite_matching)) if finite_matching.size else None
    )

    if result.failure is not None:
        status = "diverged"
    elif not has_goal:
        status = "no_goal"
    else:
        limits = (
            ("position_error", tolerances.position),
            ("orientation_error", tolerances.orientation),
            ("joint_error", tolerances.orientation),
        )
        converged = all(entry[key] is None or entry[key] <= limit for key, limit in limits)
        if converged:
            status = "converged"
        elif at_rest:
            status = "stalled"
        else:
            status = "unfinished"
    avoidance = result.avoidance
    if avoidance is not None:
        contacts = {
            (b if a == agent.name else a): value
            for (a, b), value in avoidance.pair_minimum.items()
            if agent.name in (a, b)
        }
        closest = min(contacts.items(), key=lambda item: item[1][0], default=None)
        entry["min_distance"] = (
            None
            if closest is None
            else {"distance": closest[1][0], "with": closest[0], "time": closest[1][1]}
        )
        sources = avoidance.final_sources.get(agent.name, [])
        entry["repelled_by_at_end"] = sources
        collided = sorted(name for name, (d, _) in contacts.items() if d < 0.0)
        if collided and status != "diverged":
            status = "collided"
            entry["collided_with"] = collided
        elif status == "stalled" and sources:
            status = "deadlock"
    entry["status"] = status
    if status == "stalled":
        entry["stall"] = _diagnose_stall(agent, final_q)
    if status == "deadlock":
        entry["deadlock"] = {
            "q": final_q.tolist(),
            "held_by": entry["repelled_by_at_end"],
            "explanation": "at rest short of the goal where the goal's pull and the repulsive "
            "field of the agents named balance",
        }
    return entry


def _limits_summary(agent: Agent, log: AgentLog, t: Array) -> dict[str, Any]:
    """The actuator limits, how long they acted and the largest speeds and efforts reached.

    ``time_at_saturation`` counts each logged sample at which a limit changed
    the law's τ for the interval up to the next sample (log resolution) [s].
    """
    assert agent.limits is not None and log.saturated is not None
    steps = np.diff(t)
    saturated = np.asarray(log.saturated, dtype=bool)
    seconds = float(np.sum(steps[saturated[:-1]])) if steps.size else 0.0
    state = agent.model.reduce(log.q, log.p_t)
    F_t = np.broadcast_to(state.F_t, (len(t),) + np.shape(state.F_t)[-2:])  # F̃ may be constant
    speeds = np.abs(mtv(F_t, log.nu))
    duration = float(t[-1] - t[0]) if t.size > 1 else 0.0
    return {
        **agent.limits.summary(),
        "time_at_saturation": seconds,
        "fraction_at_saturation": seconds / duration if duration > 0.0 else 0.0,
        "max_abs_tau": np.max(np.abs(log.tau), axis=0).tolist(),
        "max_actuator_speed": np.max(speeds, axis=0).tolist(),
    }


def _diagnose_stall(agent: Agent, q: Array) -> dict[str, Any]:
    """Where and how a robot stopped short of its goal."""
    model = agent.model
    n_s = getattr(model, "n_s", model.n)
    goal_s, _ = _goal(agent)
    diagnosis: dict[str, Any] = {"q": q.tolist()}
    shaping = getattr(agent.controller, "shaping", None) or getattr(
        agent.controller, "navigation", None
    )
    if shaping is not None and hasattr(model, "unconstrained_basis_s"):
        g = shaping.compute_gradient(q)[:n_s]
        D_s = np.asarray(model.unconstrained_basis_s(q[n_s:]), dtype=float)
        cosine = float(np.linalg.norm(D_s.T @ g) / (np.linalg.norm(D_s, 2) * np.linalg.norm(g)))
        diagnosis["gradient_norm"] = float(np.linalg.norm(g))
        diagnosis["alignment"] = cosine
        diagnosis["abeam"] = cosine < 0.05
        diagnosis["explanation"] = (
            "at rest with the free directions D_s orthogonal to g = dV_ds/ds != 0: a spurious "
            "equilibrium of the paper's potential (docs/theory.md, Known limits); "
            "enable stall_escape"
            if cosine < 0.05
            else "at rest away from the goal"
        )
    if goal_s is not None:
        diagnosis["distance_to_goal"] = float(np.linalg.norm(q[:n_s] - goal_s))
    return diagnosis


def summarize(
    agents: list[Agent], result: SimulationResult, duration: float, tolerances: Tolerances
) -> dict[str, Any]:
    """Whole-run summary: per-agent entries, overall status and exit code."""
    entries = {
        agent.name: summarize_agent(agent, result.agents[agent.name], result, tolerances)
        for agent in agents
    }
    statuses = [entry["status"] for entry in entries.values()]
    failed = [
        s for s in statuses if s in ("stalled", "unfinished", "diverged", "collided", "deadlock")
    ]
    team_entry, edges = None, None
    if result.team is not None:
        edges = {
            key: {
                "final_error": float(errors[-1]),
                "settling_time": first_time_inside(result.t, errors, tolerances.edge),
            }
            for key, errors in result.team.edge_errors.items()
        }
        lyapunov = result.team.lyapunov
        segments = result.team.segment
        if segments is None:
            segments = np.zeros(lyapunov.size, dtype=np.int64)
        # Inside each mode segment: H_d jumps where an agent switches branch.
        rise = max_rise_within_segments(lyapunov, segments)
        leaders = {
            agent: {
                "final_error": float(errors[-1]),
                "settling_time": first_time_inside(result.t, errors, tolerances.edge),
            }
            for agent, errors in result.team.leader_errors.items()
        }
        team_entry = {
            "lyapunov_initial": float(lyapunov[0]),
            "lyapunov_final": float(lyapunov[-1]),
            "lyapunov_max_increase": rise,
            "lyapunov_max_relative_increase": rise / max(abs(float(lyapunov[0])), 1e-300),
            "leaders": leaders,
            "consensus": all(
                float(errors[-1]) <= tolerances.edge
                for errors in [
                    *result.team.edge_errors.values(),
                    *result.team.leader_errors.values(),
                ]
            ),
        }
        dead = set(result.network.failed_at) if result.network is not None else set()
        if dead:
            # The edges of an agent whose radio failed cannot settle: the team
            # is judged on the others (and says which were left out).
            excluded = sorted(k for k in result.team.edge_errors if dead & set(k.split("--")))
            team_entry["consensus"] = all(
                float(errors[-1]) <= tolerances.edge
                for key, errors in [
                    *result.team.edge_errors.items(),
                    *result.team.leader_errors.items(),
                ]
                if key not in excluded and key not in dead
            )
            team_entry["consensus_excludes"] = excluded
        if not team_entry["consensus"]:
            failed.append("consensus")
            # Members held at rest by another's field: the team is in deadlock.
            for entry in entries.values():
                if (
                    entry["status"] == "no_goal"
                    and entry["at_rest"]
                    and entry.get("repelled_by_at_end")
                ):
                    entry["status"] = "deadlock"
                    entry["deadlock"] = {
                        "q": entry["final_q"],
                        "held_by": entry["repelled_by_at_end"],
                        "explanation": "at rest without consensus where the network's pull and "
                        "the repulsive field of the agents named balance",
                    }
                    failed.append("deadlock")
    network_entry = None
    if result.network is not None:
        network_entry = network_summary(result.network)
        for name, at in result.network.failed_at.items():
            entries[name]["failed_at"] = at
        if team_entry is not None:
            team_entry["passivity"] = result.network.guarantee
            team_entry["lyapunov_guaranteed"] = network_entry["guaranteed"]
    avoidance_entry = None
    if result.avoidance is not None:
        avoidance_entry = _avoidance_summary(result, entries)
        if not avoidance_entry["safe"]:
            failed.append("unsafe")
    simulated = float(result.t[-1]) if result.t.size else 0.0
    return {
        "duration": duration,
        "simulated_time": simulated,
        "mode": result.mode,
        "wall_time_s": result.wall_time,
        "realtime_factor": simulated / result.wall_time if result.wall_time > 0 else None,
        "rhs_evaluations": result.rhs_evaluations,
        "failure": result.failure,
        "status": "ok" if not failed else "failed",
        "exit_code": 0 if not failed else 1,
        "agents": entries,
        **({} if edges is None else {"edges": edges, "team": team_entry}),
        **({} if avoidance_entry is None else {"avoidance": avoidance_entry}),
        **({} if network_entry is None else {"network": network_entry}),
    }


def network_summary(log: Any) -> dict[str, Any]:
    """The ``network`` entry: per edge and direction, what was sent, delivered and lost.

    ``delivered`` counts messages that reached the receiver, ``stale`` those
    of them dropped as older than what it held, ``in_flight`` those still
    under way at the end; mean and max delay are over the delivered ones.
    """
    counts = log.counts
    edges: dict[str, dict[str, Any]] = {}
    for k, link in enumerate(log.links):
        delivered = int(counts.delivered[k])
        sent = int(counts.sent[k])
        lost = int(counts.lost[k])
        edges.setdefault(link.edge, {})[link.direction] = {
            "channel": log.channel[k] if log.channel else "direct",
            "sent": sent,
            "delivered": delivered,
            "lost": lost,
            "stale": int(counts.stale[k]),
            "in_flight": sent - delivered - lost,
            "mean_delay": float(counts.delay_sum[k]) / delivered if delivered else None,
            "max_delay": float(counts.delay_max[k]) if delivered else None,
        }
    energy = log.energy
    return {
        "guarantee": log.guarantee,
        "guaranteed": log.guarantee.startswith(("passive", "as without")),
        "failed": dict(log.failed_at),
        "channel_energy_final": None if energy is None or not energy.size else float(energy[-1]),
        "edges": edges,
    }


def _avoidance_summary(result: SimulationResult, entries: dict[str, Any]) -> dict[str, Any]:
    """The ``avoidance`` entry: closest approach, safety verdict, collisions, deadlocks."""
    log = result.avoidance
    assert log is not None
    closest = log.closest
    min_distance = (
        None
        if closest is None
        else {"distance": closest[0], "pair": [closest[1], closest[2]], "time": closest[3]}
    )
    collisions = [
        {"pair": [a, b], "distance": d, "time": t}
        for (a, b), (d, t) in log.pair_minimum.items()
        if d < 0.0
    ]
    below = closest is not None and closest[0] < log.safety_margin
    return {
        "reacting": log.reacting,
        "safety_margin": log.safety_margin,
        # No pair ever within influence distance: the closest approach is
        # larger than every influence distance (not measured further).
        "min_distance": min_distance,
        "below_safety_margin": bool(below),
        "collided": bool(collisions),
        "collisions": collisions,
        "deadlocks": sorted(n for n, e in entries.items() if e["status"] == "deadlock"),
        "safe": not below and not collisions,
    }
