"""The sampled closed loop: a digital controller with zero-order hold.

At each sample (rate ``control_rate``) the distances to the others are
sensed, the guards are checked and τ is computed, both with that sensing,
and held; the plant is integrated across the sample period by classical
Runge–Kutta with ``substeps`` steps (:meth:`Team.rk4`). Logs are written
into preallocated arrays as the run goes (:class:`~nhpbc.simulation.logs.Recorder`).
"""

from __future__ import annotations

import numpy as np

from ..exceptions import ConfigurationError
from .logs import Recorder
from .options import ProgressCallback, SimulationOptions, log_rate_of
from .result import SimulationResult, SwitchEvent
from .team import Team


def run_sampled(
    team: Team, options: SimulationOptions, progress: ProgressCallback | None
) -> tuple[SimulationResult, str | None, float | None]:
    """The ZOH loop over the team's groups; logs are written as the run goes."""
    assert options.control_rate is not None
    period = 1.0 / options.control_rate
    steps = int(round(options.duration * options.control_rate))
    if abs(steps * period - options.duration) > 1e-9 * options.duration:
        raise ConfigurationError(
            "control_rate", "duration must be a whole number of control periods"
        )
    rate = log_rate_of(options, len(team.agents))
    log_every = max(1, int(round(options.control_rate / rate)))
    rows = len(range(0, steps + 1, log_every)) + (1 if steps % log_every else 0)
    h = period / options.substeps
    groups = team.build_groups(options.batch)
    network = team.make_network(groups, period)
    recorder = Recorder(team, groups, rows, network)
    x = team.initial_state()
    events: list[SwitchEvent] = []
    states = [group.evaluate(x) for group in groups]
    modes = [group.initial_modes(0.0, state) for group, state in zip(groups, states, strict=True)]
    segments = [np.zeros(len(group), dtype=np.int64) for group in groups]
    failure: str | None = None
    failed_at: float | None = None
    margin = team.avoidance.report_distance if team.avoidance is not None else 0.0
    for step in range(steps + 1):
        t = step * period
        if step:
            # One reduced state per group and sample, shared by the divergence
            # check, the guards, the law and the first Runge-Kutta stage.
            states = [group.evaluate(x) for group in groups]
        bad = team.first_diverged(groups, states)
        if bad is not None:
            failure, failed_at = f"{team.agents[bad].name}: state became non-finite or unbounded", t
            break
        z = team.cooperative_array(groups, states)
        if network is not None:
            # Each agent sends its z (and b, computed from what it holds), then
            # receives what has arrived; the laws read only what was received.
            assert z is not None
            b_sent = team.steering_array(groups, states, modes, z)
            waves = network.scattering
            direct = None if waves is None else ~waves.mask
            network.send(step, t, team.message_values(z, b_sent, network.width), direct)
            network.deliver(t)
            if waves is not None:
                # Scattering ends: receive, move, and send their waves at once.
                network.send(step, t, waves.update(network, z), waves.mask, per_link=True)
        # Sense first: the guards and the law see the others where they are now.
        logged = step % log_every == 0 or step == steps
        team.sense_groups(groups, states, t, margin if logged else 0.0)
        for g, (group, state) in enumerate(zip(groups, states, strict=True)):
            modes[g], made = group.settle(t, state, modes[g], z)
            for j, guard, before, after in made:
                segments[g][j] += 1
                events.append(SwitchEvent(float(t), group.agents[j].name, guard, before, after))
        b = None if network is not None else team.steering_array(groups, states, modes, z)
        applied = [
            group.applied_inputs(state, modes[g], z, t, b)
            for g, (group, state) in enumerate(zip(groups, states, strict=True))
        ]
        taus = [a.tau for a in applied]
        if logged:
            recorder.record(t, states, taus, modes, segments, z, [a.bound for a in applied])
        if step == steps:
            break
        x = team.rk4(groups, x, states, taus, h, options.substeps)
        if progress is not None and step % 500 == 0:
            progress(t)
    if progress is not None:
        progress(recorder.last_time)
    result = recorder.result(events)
    return result, failure, failed_at
