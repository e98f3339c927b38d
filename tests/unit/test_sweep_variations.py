"""The sweep's variations: seeded, within their ranges, and the wide ones past the design's."""

import pytest

from railobs_sim.scenario import parse_scenario
from railobs_sim.sweep import DESIGN, SIDE_MU_FLOOR, VARY, WIDE, variations

CASES = 12


@pytest.mark.parametrize("plant", sorted(VARY))
def test_the_same_seed_and_ranges_give_the_same_cases_and_each_parses(plant: str) -> None:
    for ranges in (DESIGN, WIDE):
        first, again = variations(plant, CASES, 7, ranges), variations(plant, CASES, 7, ranges)
        assert [v.document for v in first] == [v.document for v in again]
        for variation in variations(plant, 72, 2026, ranges):  # a sweep's worth
            parse_scenario(variation.document, source=variation.document["scenario"]["name"])


@pytest.mark.parametrize("plant", sorted(VARY))
def test_the_wide_cases_go_past_the_design_and_the_observers_are_not_told(plant: str) -> None:
    design, wide = variations(plant, CASES, 7), variations(plant, CASES, 7, WIDE)
    assert all("radius_factor" not in v.parameters for v in design)
    radii = [float(v.parameters["radius_factor"]) for v in wide]
    assert all(1.0 - WIDE.radius_error <= r <= 1.0 + WIDE.radius_error for r in radii)
    assert len(set(radii)) == CASES  # drawn, not fixed
    for variation in wide:
        document = variation.document
        told = document["observer"]["model"]["wheel_radius_m"]
        assert document["plant"]["wheel_radius_m"] == pytest.approx(
            told * float(variation.parameters["radius_factor"])
        )
        assert WIDE.noise_factor[0] <= float(variation.parameters["noise_factor"]) <= 5.0
    noises = [float(v.parameters["noise_factor"]) for v in wide]
    assert max(noises) > DESIGN.noise_factor[1]  # twelve draws from 0.5-5: some beyond 3


def test_one_running_gear_wheel_meets_less_friction_and_none_below_the_floor() -> None:
    wide = variations("running-gear", CASES, 7, WIDE)
    for variation in wide:
        track = variation.document["track"]
        offset = track["offset"]
        wheel = str(variation.parameters["low_wheel"])
        side = float(variation.parameters["left_side_offset"]) if wheel in ("ll", "tl") else 0.0
        below = float(variation.parameters["low_wheel_offset"])
        assert below <= 0.0 and offset[wheel] == pytest.approx(side + below)
        assert min(track["mu0"]) + min(offset.values()) >= SIDE_MU_FLOOR - 1e-12
    assert min(float(v.parameters["low_wheel_offset"]) for v in wide) < -0.1
