"""The sampled closed loop: a digital controller with zero-order hold.

At each sample (rate ``control_rate``) the distances to the others are
sensed, the guards are checked and τ is computed, both with that sensing,
and held; the plant is integrated across the sample period by classical
Runge–Kutta with ``substeps`` steps (:meth:`Team.rk4`). Logs are written
into preallocated arrays as the run goes (:class:`~nhpbc.simulation.logs.Recorder`).

One loop, :func:`sample_loop`, serves every sampled run. What it trades
with the world at a sample is a :class:`SampleExchange`: nothing (every
agent in this process reads the others' true z), a simulated network
(:class:`NetworkExchange`: the laws read what the links delivered), or the
messages of other processes (:mod:`nhpbc.distributed.agent_loop`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..exceptions import ConfigurationError
from .groups import AgentGroup
from .logs import Recorder
from .options import ProgressCallback, SimulationOptions, log_rate_of
from .result import SimulationResult, SwitchEvent
from .team import Team

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Schedule:
    """The samples of a sampled run: period, count, log stride, rows, Runge–Kutta step."""

    period: float
    steps: int
    log_every: int
    rows: int
    h: float

    @classmethod
    def of(cls, options: SimulationOptions, agents: int) -> Schedule:
        """The schedule of ``options`` for a team of ``agents``.

        Raises:
            ConfigurationError: the duration is not a whole number of periods.
        """
        assert options.control_rate is not None
        period = 1.0 / options.control_rate
        steps = int(round(options.duration * options.control_rate))
        if abs(steps * period - options.duration) > 1e-9 * options.duration:
            raise ConfigurationError(
                "control_rate", "duration must be a whole number of control periods"
            )
        log_every = max(1, int(round(options.control_rate / log_rate_of(options, agents))))
        rows = len(range(0, steps + 1, log_every)) + (1 if steps % log_every else 0)
        return cls(period, steps, log_every, rows, period / options.substeps)


class SampleExchange:
    """What the loop trades with the world at each control sample (here: nothing).

    Subclasses override the hooks; the loop calls them in this order at
    sample k: :meth:`begin`, :meth:`cooperative` (the z the laws read),
    sensing with :attr:`remote`, :meth:`views` for the guards and laws,
    :meth:`steering` (the b the laws read), then :meth:`end`.
    """

    #: (q, q̇) of agents that no group here steps, by team index (sensed as obstacles).
    remote: Mapping[int, tuple[Array, Array]] | None = None

    def begin(self, step: int, t: float) -> None:
        """Sample ``step`` is due (a realtime run waits for its time here)."""

    def cooperative(
        self, step: int, t: float, states: list[Any], modes: list[Any], z: Array | None
    ) -> Array | None:
        """Every agent's z as the laws read it, from the hosted agents' own ``z``."""
        return z

    def views(self, z: Array | None, count: int) -> list[Array | None]:
        """The z each of the ``count`` groups reads (default: the same for all)."""
        return [z] * count

    def steering(self, step: int, t: float, b: Array | None) -> Array | None:
        """Every agent's b as the laws read it, from the hosted members' own ``b``."""
        return b

    #: The laws read b from ``steering`` (False: they read it from a simulated network).
    local_steering = True

    def end(self, step: int, t: float, logged: bool) -> None:
        """Sample ``step`` is done (its τ held, its logs written when ``logged``)."""


@dataclass
class LoopEnd:
    """How a sampled loop ended: its events, the last sample run, and a divergence."""

    events: list[SwitchEvent] = field(default_factory=list)
    step: int = 0
    failure: str | None = None
    failed_at: float | None = None


def sample_loop(
    team: Team,
    groups: list[AgentGroup],
    schedule: Schedule,
    substeps: int,
    recorder: Recorder,
    exchange: SampleExchange,
    progress: ProgressCallback | None = None,
) -> LoopEnd:
    """Run the ZOH loop over ``groups`` from the team's initial state (module docstring).

    ``progress`` gets the simulated time every 500 samples.
    """
    x = team.initial_state()
    end = LoopEnd()
    states = [group.evaluate(x) for group in groups]
    modes = [group.initial_modes(0.0, state) for group, state in zip(groups, states, strict=True)]
    segments = [np.zeros(len(group), dtype=np.int64) for group in groups]
    margin = team.avoidance.report_distance if team.avoidance is not None else 0.0
    for step in range(schedule.steps + 1):
        t = step * schedule.period
        end.step = step
        exchange.begin(step, t)
        if step:
            # One reduced state per group and sample, shared by the divergence
            # check, the guards, the law and the first Runge-Kutta stage.
            states = [group.evaluate(x) for group in groups]
        bad = team.first_diverged(groups, states)
        if bad is not None:
            end.failure = f"{team.agents[bad].name}: state became non-finite or unbounded"
            end.failed_at = t
            break
        z = exchange.cooperative(step, t, states, modes, team.cooperative_array(groups, states))
        # Sense first: the guards and the law see the others where they are now.
        logged = step % schedule.log_every == 0 or step == schedule.steps
        team.sense_groups(groups, states, t, margin if logged else 0.0, remote=exchange.remote)
        views = exchange.views(z, len(groups))
        for g, (group, state) in enumerate(zip(groups, states, strict=True)):
            modes[g], made = group.settle(t, state, modes[g], views[g])
            for j, guard, before, after in made:
                segments[g][j] += 1
                end.events.append(SwitchEvent(float(t), group.agents[j].name, guard, before, after))
        b = None
        if exchange.local_steering:
            b = exchange.steering(step, t, team.steering_array(groups, states, modes, views))
        applied = [
            group.applied_inputs(state, modes[g], views[g], t, b)
            for g, (group, state) in enumerate(zip(groups, states, strict=True))
        ]
        taus = [a.tau for a in applied]
        if logged:
            recorder.record(t, states, taus, modes, segments, z, [a.bound for a in applied])
        if step == schedule.steps:
            exchange.end(step, t, logged)
            break
        x = team.rk4(groups, x, states, taus, schedule.h, substeps)
        exchange.end(step, t, logged)
        if progress is not None and step % 500 == 0:
            progress(t)
    return end


class NetworkExchange(SampleExchange):
    """A simulated network (``network:``): each agent sends its z (and b), the laws read what came.

    Each agent's b is computed from what it holds before the guards of the
    sample, and travels in the same message as its z.
    """

    local_steering = False

    def __init__(self, team: Team, groups: list[AgentGroup], network: Any) -> None:
        self.team, self.groups, self.network = team, groups, network

    def cooperative(
        self, step: int, t: float, states: list[Any], modes: list[Any], z: Array | None
    ) -> Array | None:
        """Send every agent's z (and b) on its links, deliver what has arrived; z unchanged."""
        assert z is not None
        team, network = self.team, self.network
        b_sent = team.steering_array(self.groups, states, modes, z)
        waves = network.scattering
        direct = None if waves is None else ~waves.mask
        network.send(step, t, team.message_values(z, b_sent, network.width), direct)
        network.deliver(t)
        if waves is not None:
            # Scattering ends: receive, move, and send their waves at once.
            network.send(step, t, waves.update(network, z), waves.mask, per_link=True)
        return z


def run_sampled(
    team: Team, options: SimulationOptions, progress: ProgressCallback | None
) -> tuple[SimulationResult, str | None, float | None]:
    """The ZOH loop over the team's groups; logs are written as the run goes."""
    schedule = Schedule.of(options, len(team.agents))
    groups = team.build_groups(options.batch)
    network = team.make_network(groups, schedule.period)
    recorder = Recorder(team, groups, schedule.rows, network)
    exchange = NetworkExchange(team, groups, network) if network is not None else SampleExchange()
    end = sample_loop(team, groups, schedule, options.substeps, recorder, exchange, progress)
    if progress is not None:
        progress(recorder.last_time)
    return recorder.result(end.events), end.failure, end.failed_at
