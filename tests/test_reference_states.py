"""One agent at seeded random states: nhpbc's per-agent API against the frozen reference.

Each case takes one agent from a shipped scenario, built by both packages
(tests/reference/adapters.py), and evaluates at ``SAMPLES`` seeded random
states (q, ν) — p̃ = M̃(q) ν from the reference, then the same (q, p̃) on
both sides:

- the reduced model ``model.reduce(q, p_t)``: ν, q̇, p, Y, ∂H̃/∂q;
- the law in its initial mode (``controller.initial_mode``) and in the modes
  reached from it through the guards listed in the case
  (``controller.transition``): τ (``compute_input``, team agents with their
  neighbours' z by name), H_d and V_d (``compute_energy``), the guards
  (``compute_guards``) and the branch code; for team agents also z.

Every float matches to ``TOL`` element by element: ``|new - ref| <= TOL *
(1 + |ref|)``; branch codes are equal. Modes are never built here, only
obtained from each side's own controller.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from reference import adapters
from reference.adapters import array_difference, evaluate_law, is_team_member

TOL = 1e-12
#: In a re-aim mode the aim r_a is a BFGS minimum (gtol 1e-10): a faithful
#: re-implementation may land on it only to ~1e-10, so τ and V_d there get this.
TOL_REAIM = 1e-8
SAMPLES = 32
#: Fields of the reduced state compared.
STATE_FIELDS = ("nu", "qdot", "p", "Y", "dH_dq")


@dataclass(frozen=True)
class Case:
    """One agent of a shipped scenario and how to sample its states.

    Attributes:
        id: test id.
        scenario: shipped scenario (file stem).
        agent: agent name in it.
        spread: half-width of the uniform box around q0 per coordinate (or one for all).
        follow: guards to fire one after the other from the initial mode
            (each mode reached is compared too).
        drop: top-level scenario keys removed first (avoidance: its repulsion
            is sensed by the simulator, not by a lone law).
        reaim_after: index in ``follow`` from which the modes are re-aim modes
            (compared to TOL_REAIM); None: none is.
    """

    id: str
    scenario: str
    agent: str
    spread: float | tuple[float, ...] = 1.0
    follow: tuple[int, ...] = ()
    drop: tuple[str, ...] = ()
    reaim_after: int | None = None
    #: Guard indices whose values changed by design since the reference was
    #: frozen, with the reason; they are not compared (everything else is).
    changed_guards: tuple[tuple[int, str], ...] = ()


#: The stall remedy's guards after issue 13 (docs/theory.md §6.3): the stall
#: test follows the tolerances and the gains (min_distance, stall speed), and
#: the re-aim ends only once the storage of branch 1 has fallen below κ times
#: its value at the stall. Tested in tests/test_stall_escape.py.
REAIM_GUARDS = (
    (1, "stall: min_distance from the tolerances, stall speed from the gains"),
    (2, "aligned: the energy condition of the finiteness argument"),
)

WHEELED = (2.0, 2.0, np.pi)
CASES = [
    # PcdController, orientation free (no goal_r), built-in differential drive.
    Case("differential_drive", "paper_single_robot", "proposed", WHEELED),
    # PcdController with goal_r: branch 1, then branch 2 (guard 0).
    Case("differential_drive_goal_r", "full_state", "robot", WHEELED, follow=(0,)),
    Case("urdf_wheeled", "diff_drive_urdf", "robot", WHEELED),
    # Knife edge with stall_escape: branch 1, re-aim (guard 1), back to 1 (guard 2).
    Case(
        "knife_edge_stall_escape",
        "knife_edge",
        "blade",
        WHEELED,
        (1, 2),
        reaim_after=0,
        changed_guards=REAIM_GUARDS,
    ),
    # PcdController with stall_escape on a URDF robot (its avoidance left out).
    Case(
        "urdf_wheeled_stall_escape",
        "swap_8_ddr",
        "r0",
        WHEELED,
        (1,),
        ("avoidance", "controller.goal_force_limit"),
        0,
        changed_guards=REAIM_GUARDS,
    ),
    # Team PCD law: the leader and a member of the formation.
    Case("team_pcd_leader", "ddr_formation", "c", WHEELED),
    Case("team_pcd_member", "ddr_formation", "a1", WHEELED),
    Case("pvtol", "pvtol_hover", "pvtol", (1.0, 1.0, 0.6)),
    Case("pvtol_team", "pvtol_arms_docking", "pvtol", (1.0, 1.0, 0.6)),
    Case("cart_pendulum", "cart_pendulum_upright", "pendulum", (0.4, 1.0)),
    Case("cart_pendulum_team", "valk2018_pendulums", "D", (0.4, 1.0)),
    Case("point_mass_leader", "valk2018_pendulums", "F", 1.0),
    Case("arm3", "arm3_reach", "arm3", 1.0),
    Case("arm3_team", "paper_heterogeneous", "arm1", 1.0, drop=("avoidance",)),
    # PBSC: first heading, then the next (guard 0), then back to the first.
    Case("pbsc", "paper_single_robot", "pbsc", WHEELED, follow=(0, 0)),
]


def sample_q(rng: np.random.Generator, agent: Any, spread: float | tuple[float, ...]) -> np.ndarray:
    """A configuration in the box q0 ± spread."""
    q0 = np.asarray(agent.q0, dtype=float)
    return q0 + rng.uniform(-1.0, 1.0, q0.size) * np.broadcast_to(spread, q0.shape)


def neighbour_z(
    rng: np.random.Generator, ref_scenario: Any, ref_agent: Any
) -> dict[str, np.ndarray]:
    """The neighbours' z at random configurations of theirs (read on the reference side)."""
    out = {}
    for name in ref_agent.controller.neighbours:
        other = adapters.agent_by_name(ref_scenario, name)
        q = sample_q(rng, other, 1.0)
        out[name] = np.array(other.controller.compute_cooperative_variable(q), dtype=float)
    return out


def test_reference_is_frozen_and_self_contained():
    """nhpbc_ref is byte for byte the snapshot, imports only itself, and nhpbc never imports it."""
    import hashlib
    import re

    folder = adapters.HERE
    manifest = {}
    for line in (folder / "MANIFEST.sha256").read_text(encoding="utf-8").splitlines():
        if line and not line.startswith("#"):
            digest, path = line.split(maxsplit=1)
            manifest[path] = digest
    files = sorted(p.relative_to(folder).as_posix() for p in (folder / "nhpbc_ref").rglob("*.py"))
    assert files == sorted(manifest), "files were added to or removed from nhpbc_ref/"
    edited = [
        path
        for path in files
        if hashlib.sha256((folder / path).read_bytes()).hexdigest() != manifest[path]
    ]
    assert edited == [], f"the frozen reference was edited: {edited} (tests/reference/README.md)"
    absolute = re.compile(r"^\s*(from|import)\s+nhpbc\b", re.MULTILINE)
    assert [p for p in files if absolute.search((folder / p).read_text(encoding="utf-8"))] == []
    package = adapters.ROOT / "nhpbc"
    assert [p for p in package.rglob("*.py") if "nhpbc_ref" in p.read_text(encoding="utf-8")] == []


def test_cases_cover_the_families():
    ids = {case.id for case in CASES}
    assert len(ids) == len(CASES)
    assert {case.scenario for case in CASES} <= set(adapters.scenario_names())


@pytest.mark.parametrize("case", CASES, ids=[case.id for case in CASES])
def test_agent_matches_reference_at_random_states(case: Case):
    ref_scenario, _, ref_agent, new_agent = adapters.agent_pair(
        case.scenario, case.agent, case.drop
    )
    team = is_team_member(ref_agent)
    if team:
        assert set(new_agent.controller.neighbours) == set(ref_agent.controller.neighbours)
    seed = zlib.crc32(case.id.encode())
    rng = np.random.default_rng(seed)
    r = ref_agent.model.n - ref_agent.model.k
    problems: list[str] = []
    for k in range(SAMPLES):
        q = sample_q(rng, ref_agent, case.spread)
        nu = rng.uniform(-1.0, 1.0, r)
        p_t = ref_agent.model.reduce(q, np.zeros(r)).M_t @ nu
        z = neighbour_z(rng, ref_scenario, ref_agent) if team else None
        t = float(rng.uniform(0.0, 5.0))
        where = f"{case.id} (agent '{case.agent}' of {case.scenario}), sample {k} (seed {seed})"

        ref_state = ref_agent.model.reduce(q.copy(), p_t.copy())
        new_state = new_agent.model.reduce(q.copy(), p_t.copy())
        for field in STATE_FIELDS:
            message = array_difference(
                getattr(ref_state, field), getattr(new_state, field), TOL, f"{where}: {field}"
            )
            if message:
                problems.append(message)
        if team:
            message = array_difference(
                ref_agent.controller.compute_cooperative_variable(q.copy()),
                new_agent.controller.compute_cooperative_variable(q.copy()),
                TOL,
                f"{where}: z",
            )
            if message:
                problems.append(message)

        ref_mode = ref_agent.controller.initial_mode(t, ref_state)
        new_mode = new_agent.controller.initial_mode(t, new_state)
        modes = [("initial mode", ref_mode, new_mode, TOL)]
        for step, guard in enumerate(case.follow):
            ref_mode = ref_agent.controller.transition(t, ref_state, ref_mode, guard)
            new_mode = new_agent.controller.transition(t, new_state, new_mode, guard)
            reaim = case.reaim_after is not None and step >= case.reaim_after
            modes.append((f"after guard {guard} (step {step})", ref_mode, new_mode, TOL))
            if reaim and guard == 1:
                modes[-1] = (modes[-1][0] + ", re-aim", ref_mode, new_mode, TOL_REAIM)
        for label, ref_m, new_m, tol in modes:
            ref_out = evaluate_law(ref_agent, ref_state, ref_m, z, t)
            new_out = evaluate_law(new_agent, new_state, new_m, z, t)
            if ref_out["branch"] != new_out["branch"]:
                problems.append(
                    f"{where}, {label}: branch {new_out['branch']}, reference {ref_out['branch']}"
                )
            changed = [index for index, _ in case.changed_guards]
            for quantity in ("tau", "H_d", "V_d", "guards"):
                ref_value, new_value = ref_out[quantity], new_out[quantity]
                if quantity == "guards" and changed:
                    keep = [i for i in range(np.size(ref_value)) if i not in changed]
                    ref_value = np.asarray(ref_value)[keep]
                    new_value = np.asarray(new_value)[keep]
                message = array_difference(
                    ref_value, new_value, tol, f"{where}, {label}: {quantity}"
                )
                if message:
                    problems.append(message)
        if problems:
            problems.append(f"{where}: q = {q.tolist()}, nu = {nu.tolist()}, t = {t}")
            break
    assert not problems, "nhpbc differs from the reference:\n" + "\n".join(problems)
