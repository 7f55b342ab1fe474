"""Khatib's repulsive field and its velocity-dependent variant (docs/theory.md §10)."""

import numpy as np
import pytest

from nhpbc.exceptions import ConfigurationError
from nhpbc.potentials.repulsive_potential import RepulsionPotential, RepulsivePotential


def test_value_matches_khatib_closed_form():
    field = RepulsivePotential(gain=0.3, influence_distance=0.8)
    rho = np.array([0.1, 0.4, 0.79, 0.8, 1.5])
    expected = np.where(rho < 0.8, 0.5 * 0.3 * (1 / rho - 1 / 0.8) ** 2, 0.0)
    assert np.allclose(field.compute_value(rho), expected, rtol=1e-14, atol=0)


@pytest.mark.parametrize("approach", [0.0, 0.7])
def test_derivatives_match_finite_differences(approach):
    field = RepulsivePotential(gain=0.3, influence_distance=0.8, max_deceleration=2.0)
    h = 1e-6
    for rho in np.linspace(0.05, 1.3, 37):
        fd = (field.compute_value(rho + h, approach) - field.compute_value(rho - h, approach)) / (
            2 * h
        )
        assert float(field.compute_derivative(rho, approach)) == pytest.approx(
            float(fd), rel=1e-6, abs=1e-7
        )
        fd2 = (
            field.compute_derivative(rho + h, approach)
            - field.compute_derivative(rho - h, approach)
        ) / (2 * h)
        assert float(field.compute_second_derivative(rho, approach)) == pytest.approx(
            float(fd2), rel=1e-5, abs=1e-5
        )


def test_field_is_c1_at_the_influence_distance_and_pushes_apart():
    field = RepulsivePotential(gain=1.0, influence_distance=0.5)
    assert float(field.compute_value(0.5 - 1e-9)) < 1e-15
    assert abs(float(field.compute_derivative(0.5 - 1e-9))) < 1e-7
    assert float(field.compute_derivative(0.2)) < 0.0  # U falls as ρ grows: force apart


def test_velocity_dependent_influence_grows_with_approach_speed_only():
    field = RepulsivePotential(gain=1.0, influence_distance=0.5, max_deceleration=2.0)
    assert float(field.compute_influence(0.0)) == 0.5
    assert float(field.compute_influence(-1.0)) == 0.5  # moving apart: no widening
    assert float(field.compute_influence(2.0)) == pytest.approx(0.5 + 4.0 / 4.0)
    # At 0.7 m a fast approach is felt, a slow one is not.
    assert float(field.compute_value(0.7, 2.0)) > 0.0
    assert float(field.compute_value(0.7, 0.0)) == 0.0


def test_distance_is_floored_so_the_field_stays_finite():
    field = RepulsivePotential(gain=1.0, influence_distance=0.5, min_distance=1e-3)
    for rho in (0.0, -0.01):
        assert np.isfinite(field.compute_value(rho))
        assert np.isfinite(field.compute_derivative(rho))


@pytest.mark.parametrize(
    "kwargs, field_name",
    [
        ({"gain": -1.0, "influence_distance": 0.5}, "avoidance.gain"),
        ({"gain": 1.0, "influence_distance": 0.0}, "avoidance.influence_distance"),
        ({"gain": 1.0, "influence_distance": 0.5, "max_deceleration": -2.0}, "max_deceleration"),
    ],
)
def test_bad_parameters_are_refused_naming_the_field(kwargs, field_name):
    with pytest.raises(ConfigurationError) as info:
        RepulsivePotential(**kwargs)
    assert field_name in str(info.value)


def test_repulsion_potential_resenses_at_another_configuration():
    calls = []

    def provider(q):
        calls.append(q.copy())
        return float(q @ q), 2 * q, 2 * np.eye(2)

    potential = RepulsionPotential(2, provider=provider)
    q0 = np.array([0.1, 0.2])
    potential.set(q0, *provider(q0))
    assert potential.compute_value(q0) == pytest.approx(0.05)
    assert len(calls) == 1
    q1 = np.array([0.3, 0.0])
    assert np.allclose(potential.compute_gradient(q1), [0.6, 0.0])
    assert len(calls) == 2
    bare = RepulsionPotential(2)
    bare.set(q0, 1.0, np.zeros(2), np.zeros((2, 2)))
    with pytest.raises(RuntimeError):
        bare.compute_value(q1)


def test_steering_field_is_khatib_far_and_linear_with_bounded_force_near():
    field = RepulsivePotential(gain=0.2, influence_distance=0.6)
    F_s = field.steering_force
    assert F_s == pytest.approx(4 * 0.2 / 0.6**3)
    rho_s = field.compute_saturation_distance()
    assert -float(field.compute_derivative(rho_s)) == pytest.approx(F_s, rel=1e-12)
    for rho in (0.59, 0.4, rho_s + 1e-9):
        u, du, d2u = field.compute_steering_terms(rho)
        assert u == pytest.approx(float(field.compute_value(rho)), rel=1e-9)
        assert du == pytest.approx(float(field.compute_derivative(rho)), rel=1e-6)
    # Below ρ_s: linear, C¹ at ρ_s, force never above F_s.
    u_at, du_at, _ = field.compute_steering_terms(rho_s)
    for rho in (rho_s - 1e-9, 0.1, 0.01, 0.0):
        u, du, d2u = field.compute_steering_terms(rho)
        assert du == pytest.approx(-F_s) and d2u == 0.0
        assert u == pytest.approx(u_at + F_s * (rho_s - rho))
    assert du_at == pytest.approx(-F_s, rel=1e-9)


def test_saturation_distance_grows_with_the_approach_speed():
    field = RepulsivePotential(gain=0.2, influence_distance=0.6, max_deceleration=1.0)
    assert field.compute_saturation_distance(1.0) > field.compute_saturation_distance(0.0)


@pytest.mark.parametrize("max_deceleration", [None, 1.5])
def test_scalar_fast_path_equals_the_array_methods(max_deceleration):
    field = RepulsivePotential(0.2, 0.6, max_deceleration, steering_force=3.0)
    for rho in (0.0005, 0.01, 0.05, 0.2, 0.45, 0.59, 0.7, 2.0):
        for v in (0.0, 0.8, -0.5):
            terms = field.compute_terms(rho, v)
            expected = (
                float(field.compute_value(rho, v)),
                float(field.compute_derivative(rho, v)),
                float(field.compute_second_derivative(rho, v)),
                *field.compute_steering_terms(rho, v),
            )
            if expected[0] == 0.0:
                expected = (0.0,) * 6  # beyond the influence: nothing, steering included
            assert np.allclose(terms, expected, rtol=1e-12, atol=1e-14), (rho, v)
