"""The frozen reference ``nhpbc_ref`` and the package under test ``nhpbc``, side by side.

Both sides are reached the same way: a shipped scenario file is read into a
dict, built by the package's own ``io.scenario_from_dict``, simulated by its
``simulate`` and summarised as ``nhpbc run`` does (cli.py ``_run``). On the
``nhpbc`` side only public API is used, so these adapters keep working while
the package's internals change:

- ``nhpbc.io.scenario_from_dict(data, base_dir)`` → a scenario with
  ``.agents`` (``.name``, ``.model``, ``.controller``, ``.q0``, ``.nu0``),
  ``.options``, ``.graph``, ``.avoidance`` and ``.tolerances``;
- ``nhpbc.simulate(agents, options, graph=..., avoidance=...)`` → a
  ``SimulationResult`` (``.t``, ``.agents[name]``, ``.events``, ``.failure``);
- ``nhpbc.io.trajectory_arrays(result)`` (what trajectory.npz holds);
- ``nhpbc.simulation.analysis.summarize`` and ``Tolerances`` (summary.json);
- per agent: ``model.reduce(q, p_t)``, ``controller.initial_mode(t, state)``,
  ``controller.compute_input(state, mode[, neighbour_z])``,
  ``controller.compute_energy(state, mode)``,
  ``controller.compute_guards(t, state, mode[, neighbour_z])``,
  ``controller.transition(t, state, mode, guard)``, ``controller.branch_code(mode)``.

Modes are only ever obtained from ``initial_mode`` and ``transition`` of the
side they are used on, never built here: their type may differ between the
two packages. Whatever is *decided* from an agent's internals (is it a team
member, who are its neighbours) is read on the reference side, which is frozen.

The reference is importable as the top-level package ``nhpbc_ref``: this
module puts its own folder on ``sys.path``. Nothing in ``nhpbc`` imports it.
"""

from __future__ import annotations

import copy
import importlib
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SCENARIOS = ROOT / "scenarios"

if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import nhpbc_ref  # noqa: E402

import nhpbc  # noqa: E402


@dataclass(frozen=True)
class Package:
    """One side of a comparison: the reference or the package under test."""

    label: str
    module: ModuleType

    def submodule(self, name: str) -> ModuleType:
        """``<package>.<name>``, e.g. ``io`` or ``simulation.analysis``."""
        return importlib.import_module(f"{self.module.__name__}.{name}")

    def load(self, data: dict[str, Any], base_dir: Path = SCENARIOS) -> Any:
        """Build a scenario from a mapping (a private copy of ``data``)."""
        return self.submodule("io").scenario_from_dict(copy.deepcopy(data), base_dir)

    def simulate(self, scenario: Any) -> Any:
        """Run a built scenario as ``nhpbc run`` does (no progress bar)."""
        return self.module.simulate(
            scenario.agents, scenario.options, graph=scenario.graph, avoidance=scenario.avoidance
        )

    def summarize(self, scenario: Any, result: Any) -> dict[str, Any]:
        """summary.json of a run, as ``nhpbc run`` builds it (statuses, exit code, ...)."""
        analysis = self.submodule("simulation.analysis")
        tol = scenario.tolerances
        return analysis.summarize(
            scenario.agents,
            result,
            scenario.options.duration,
            analysis.Tolerances(
                position=tol.position,
                orientation=tol.orientation,
                settle_position=tol.settle_position,
                rest_speed=tol.rest_speed,
                edge=tol.edge,
            ),
        )

    def trajectory_arrays(self, result: Any) -> dict[str, np.ndarray]:
        """trajectory.npz of a run: ``t`` and ``<agent>/<quantity>``."""
        return self.submodule("io").trajectory_arrays(result)


REFERENCE = Package("reference", nhpbc_ref)
NEW = Package("nhpbc", nhpbc)


# -- scenarios ----------------------------------------------------------------


def scenario_names() -> list[str]:
    """The shipped scenarios the reference can run, scenarios/*.yaml, by file stem.

    Scenarios with a ``network:`` section (issue 14) are left out: the
    reference predates the simulated network. They are run by
    tests/test_scenarios.py and checked in tests/test_network.py.
    """
    return sorted(
        path.stem
        for path in SCENARIOS.glob("*.yaml")
        if "network" not in (yaml.safe_load(path.read_text(encoding="utf-8")) or {})
    )


def scenario_data(name: str) -> dict[str, Any]:
    """The parsed YAML of a shipped scenario (anchors and ``<<`` merges resolved)."""
    data = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text(encoding="utf-8"))
    assert isinstance(data, dict), name
    return data


#: Keys the reference predates, removed from its copy of a scenario: with
#: them left out the reference does what ``nhpbc`` does with them off
#: (``model.limits: false``: no actuator limits).
NEW_MODEL_KEYS = ("limits",)


def strip_new_keys(data: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``data`` without the keys of NEW_MODEL_KEYS in any agent's model."""
    data = copy.deepcopy(data)
    for agent in data.get("agents") or []:
        model = agent.get("model") if isinstance(agent, dict) else None
        if isinstance(model, dict):
            for key in NEW_MODEL_KEYS:
                model.pop(key, None)
    return data


def without_limits(data: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``data`` with every agent's actuator limits off (``model.limits: false``)."""
    data = copy.deepcopy(data)
    for agent in data.get("agents") or []:
        agent["model"] = {**agent["model"], "limits": False}
    return data


def with_reference_defaults(data: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``data`` that states the reference's defaults where nhpbc's changed.

    By design (issue 13) nhpbc's ``pcd_ida_pbc`` re-aims at stalls unless told
    otherwise and its models apply the URDF's actuator limits; the reference
    did neither. Stating ``stall_escape: false`` and ``model.limits: false``
    where the scenario is silent makes nhpbc build what the reference builds,
    so a comparison still checks the law and the model the reference had.
    """
    data = without_limits(data)
    for agent in data.get("agents") or []:
        law = agent.get("controller")
        if isinstance(law, dict) and law.get("type") == "pcd_ida_pbc":
            agent["controller"] = {**law, "stall_escape": law.get("stall_escape", False)}
    return data


def reference_data(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` for the reference: every agent on its own (``integrator.batch: never``)."""
    data = strip_new_keys(data)
    integrator = dict(data.get("integrator") or {})
    integrator["batch"] = "never"
    data["integrator"] = integrator
    return data


def new_data(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` for nhpbc: a team's wheeled members on the reference's law.

    The reference predates the one-hop wheeled team law (docs/theory.md
    §9.6), nhpbc's default since issue 14; the earlier law is kept as
    ``graph.wheeled_law: neighbours_frozen`` and compared here. The one-hop
    law has its own tests (tests/test_wheeled_team_law.py).
    """
    data = copy.deepcopy(data)
    if isinstance(data.get("graph"), dict):
        data["graph"].setdefault("wheeled_law", "neighbours_frozen")
    return data


def load_pair(data: dict[str, Any]) -> tuple[Any, Any]:
    """(reference scenario on its per-agent path, nhpbc scenario on the reference's laws)."""
    return REFERENCE.load(reference_data(data)), NEW.load(new_data(data))


def load_pair_as_reference(data: dict[str, Any]) -> tuple[Any, Any]:
    """Like :func:`load_pair`, with nhpbc's actuator limits off (the reference has none)."""
    return REFERENCE.load(reference_data(data)), NEW.load(new_data(without_limits(data)))


def agent_pair(scenario: str, agent: str, drop: tuple[str, ...] = ()) -> tuple[Any, Any, Any, Any]:
    """(reference scenario, nhpbc scenario, reference agent, nhpbc agent) for one agent.

    Both are built from the same shipped scenario; ``drop`` removes top-level
    keys from its dict first (e.g. ``avoidance``, whose repulsion is sensed by
    the simulator, not by a lone law; ``controller.<key>``: that key of every
    agent's law). nhpbc gets the reference's defaults stated
    where its own changed (:func:`with_reference_defaults`).
    """
    data = scenario_data(scenario)
    for key in drop:
        if key.startswith("controller."):  # a key of every agent's law (newer than the reference)
            for entry in data.get("agents", []):
                entry.get("controller", {}).pop(key.split(".", 1)[1], None)
        else:
            data.pop(key, None)
    ref_scenario, new_scenario = (
        REFERENCE.load(reference_data(data)),
        NEW.load(with_reference_defaults(data)),
    )
    return (
        ref_scenario,
        new_scenario,
        agent_by_name(ref_scenario, agent),
        agent_by_name(new_scenario, agent),
    )


def agent_by_name(scenario: Any, name: str) -> Any:
    """The agent called ``name`` in a built scenario."""
    for agent in scenario.agents:
        if agent.name == name:
            return agent
    raise KeyError(f"no agent '{name}' in scenario '{scenario.name}'")


# -- comparisons --------------------------------------------------------------


def _where(index: tuple[int, ...], times: np.ndarray | None) -> str:
    if times is not None and index:
        row = index[0]
        column = f", component {list(index[1:])}" if len(index) > 1 else ""
        return f"at t = {float(times[row]):.6g} s (sample {row}{column})"
    return f"at index {index}" if index else ""


def array_difference(
    ref: Any, new: Any, tol: float, what: str, times: np.ndarray | None = None
) -> str | None:
    """None if ``new`` matches ``ref``, else a message naming where and by how much.

    Floats match when, element by element, ``|new - ref| <= tol * (1 + |ref|)``
    (mixed absolute/relative, max norm over samples and components); NaN and
    ±inf must sit in the same places with the same value. Integer arrays
    (branch codes) must be equal. ``times`` (one per first-axis row) turns
    the first index into a time in the message.
    """
    ref_a, new_a = np.asarray(ref), np.asarray(new)
    if ref_a.shape != new_a.shape:
        return f"{what}: shape {new_a.shape}, reference {ref_a.shape}"
    if ref_a.size == 0:
        return None
    if ref_a.dtype.kind in "iub" and new_a.dtype.kind in "iub":
        unequal = ref_a != new_a
        if not unequal.any():
            return None
        index = tuple(int(i) for i in np.argwhere(unequal)[0])
        return (
            f"{what}: {int(unequal.sum())} entries differ, first {_where(index, times)}: "
            f"new {new_a[index].item()!r}, reference {ref_a[index].item()!r} (must be equal)"
        )
    ref_f, new_f = ref_a.astype(float), new_a.astype(float)
    finite_ref, finite_new = np.isfinite(ref_f), np.isfinite(new_f)
    same_special = np.where(
        finite_ref | finite_new,
        finite_ref == finite_new,
        (np.isnan(ref_f) & np.isnan(new_f)) | (ref_f == new_f),
    )
    if not same_special.all():
        index = tuple(int(i) for i in np.argwhere(~same_special)[0])
        return (
            f"{what}: non-finite mismatch {_where(index, times)}: "
            f"new {float(new_f[index])!r}, reference {float(ref_f[index])!r}"
        )
    both = finite_ref & finite_new
    ref_f, new_f = np.where(both, ref_f, 0.0), np.where(both, new_f, 0.0)
    diff = np.abs(new_f - ref_f)
    allowed = tol * (1.0 + np.abs(ref_f))
    ratio = diff / allowed
    if float(ratio.max()) <= 1.0:
        return None
    index = tuple(int(i) for i in np.unravel_index(int(np.argmax(ratio)), ratio.shape))
    where = _where(index, times)
    message = (
        f"{what}: differs{' ' + where if where else ''} by {float(diff[index]):.3e} "
        f"(allowed {float(allowed[index]):.3e} = {tol:g}·(1 + |ref|); "
        f"new {float(new_f[index]):.17g}, reference {float(ref_f[index]):.17g})"
    )
    if diff.size > 1:
        message += f"; largest |difference| of all {diff.size} entries {float(diff.max()):.3e}"
    return message


def largest_difference(ref: Any, new: Any) -> float:
    """max |new - ref| over the finite entries (0 for empty or all non-finite)."""
    ref_f, new_f = np.asarray(ref, dtype=float), np.asarray(new, dtype=float)
    if ref_f.shape != new_f.shape:
        return float("inf")
    both = np.isfinite(ref_f) & np.isfinite(new_f)
    return float(np.max(np.abs(new_f[both] - ref_f[both]), initial=0.0))


# -- per-agent evaluation -----------------------------------------------------


def is_team_member(agent: Any) -> bool:
    """The agent's law reads its neighbours' z (decided on the reference side)."""
    return bool(getattr(agent.controller, "cooperative", False))


def evaluate_law(
    agent: Any, state: Any, mode: Any, neighbour_z: dict[str, np.ndarray] | None, t: float = 0.0
) -> dict[str, Any]:
    """τ, H_d, V_d, the guards and the branch code of ``agent`` at ``state`` in ``mode``.

    τ is computed first: a team law's energies use the neighbours' z of its
    last input.
    """
    controller = agent.controller
    if neighbour_z is None:
        tau = controller.compute_input(state, mode)
        guards = controller.compute_guards(t, state, mode)
    else:
        tau = controller.compute_input(state, mode, neighbour_z)
        guards = controller.compute_guards(t, state, mode, neighbour_z)
    energy = controller.compute_energy(state, mode)
    H_d = energy.H_d if hasattr(energy, "H_d") else energy[0]
    V_d = energy.V_d if hasattr(energy, "V_d") else energy[1]
    return {
        "tau": np.asarray(tau, dtype=float),
        "H_d": float(H_d),
        "V_d": float(V_d),
        "guards": np.asarray(guards, dtype=float),
        "branch": int(controller.branch_code(mode)),
    }
