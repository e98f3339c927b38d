"""The Davis formula of paper 3 (P3-3), converted from km/h to SI."""

import pytest

from railobs.resistance import DavisResistance

E1000 = DavisResistance(mass_kg=72000.0, axles=4, frontal_area_m2=10.0)


def test_example_of_models_md() -> None:
    """72 t, 4 axles, 80 km/h, 10 m^2: about 4.4 kN."""
    assert E1000.magnitude_n(80 / 3.6) == pytest.approx(
        6.4e-3 * 72000 + 129 * 4 + 9.1e-5 * 72000 * 80 + 0.045 * 10 * 80**2
    )
    assert E1000.magnitude_n(80 / 3.6) == pytest.approx(4381, abs=1)


@pytest.mark.parametrize("v_mps", [0.5, 5.0, 22.2, 40.0])
def test_si_speed_terms(v_mps: float) -> None:
    """In m/s the speed terms are 3.276e-4 M |v| and 0.5832 A v^2."""
    si = 6.4e-3 * 72000 + 129 * 4 + 3.276e-4 * 72000 * v_mps + 0.5832 * 10 * v_mps**2
    assert E1000.magnitude_n(v_mps) == pytest.approx(si, rel=1e-9)


def test_opposes_motion_and_vanishes_at_standstill() -> None:
    assert E1000.force_n(10.0) > 0 > E1000.force_n(-10.0)
    assert E1000.force_n(0.0) == 0.0
    assert abs(E1000.force_n(1e-4)) < 0.01 * E1000.magnitude_n(0.0)


@pytest.mark.parametrize("v_mps", [-3.0, 0.01, 0.0, 15.0])
def test_slope_matches_finite_difference(v_mps: float) -> None:
    h = 1e-6
    numeric = (E1000.force_n(v_mps + h) - E1000.force_n(v_mps - h)) / (2 * h)
    assert E1000.slope_n_per_mps(v_mps) == pytest.approx(numeric, rel=1e-5)
