"""A seeded subset of the robustness sweep (``make sweep`` runs it all): what holds off the
papers' cases, measured by running the observers on variations they were not tuned on.

The targets are coverage >= 90 % and no valid estimate far off; what is asserted
here is what the observers reach today over the subset, each bound beside the target
(``docs/sweep.md`` has the full sweep's figures).
"""

import functools

import pytest

from railobs_sim.reference import integration_error
from railobs_sim.runner import simulate
from railobs_sim.scenario import parse_scenario
from railobs_sim.sweep import UNEQUIPPED, WIDE, CaseResult, Variation, run_case, variations

SEED = 2026
SUBSET = {"running-gear": 4, "locomotive": 2}
BASELINES = ("open-loop", "wheel-speed")
HELD_TO_THEIR_SIGMA = ("ekf-mu", f"ekf-mu{UNEQUIPPED}", "robust-lmi", "mass-ekf")
"""The observers whose valid estimates are held to 5 % beyond 3 sigma here. ekf-pe's wheel
speeds (paper 1's loose Z) are held to 10 %: over the full sweep they are up to 3 % (37 %
before their sigma counted the innovations' mean, 5.3 % while it counted only offsets beyond
3 deviations); ``docs/sweep.md``."""
LOOSELY_HELD = {"ekf-pe": 0.1}


@functools.cache
def _case(plant: str, case: int) -> CaseResult:
    return run_case(variations(plant, SUBSET[plant], SEED)[case])


def _cases() -> list[tuple[str, int]]:
    return [(plant, case) for plant, count in SUBSET.items() for case in range(count)]


def _slowest_braking() -> Variation:
    """The wheelset's variation braking from the lowest speed: a stop within a minute."""
    return min(
        variations("braked-wheelset", 4, SEED), key=lambda v: float(v.parameters["speed_kmh"])
    )


@functools.cache
def _wheelset_case() -> CaseResult:
    return run_case(_slowest_braking())


def _all() -> list[CaseResult]:
    return [_case(plant, case) for plant, case in _cases()] + [_wheelset_case()]


@pytest.mark.parametrize(("plant", "case"), _cases())
def test_no_valid_estimate_is_often_far_off_its_published_uncertainty(
    plant: str, case: int
) -> None:
    """Within 3 sigma on at least 95 % of the ticks it is flagged valid (the rest: mostly the
    ticks between a step in the track's friction and the innovations that show it; for a
    Gaussian error it would be 99.7 %)."""
    result = _case(plant, case)
    judged = 0
    for observer, metrics in result.metrics.items():
        assert metrics["finite"], observer
        if observer in HELD_TO_THEIR_SIGMA:
            bound = 0.05
        elif observer in LOOSELY_HELD:
            bound = LOOSELY_HELD[observer]
        else:
            continue
        shares = {n: s for n, s in metrics["valid_beyond_3sigma"].items() if s is not None}
        judged += len(shares)  # an estimate never flagged valid has no share to judge
        for name, share in shares.items():
            assert share <= bound, (observer, name, share, result.variation)
    assert judged, "no estimate of this case was ever flagged valid"


def test_the_wheelset_observers_on_a_stop_braking_off_the_papers_cases() -> None:
    result = _wheelset_case()
    kf, pe_pi, open_loop = (result.metrics[o] for o in ("disturbance-kf", "pe-pi", "open-loop"))
    assert kf["brake_distance_err_m"] <= 0.08  # the target, worst case
    assert pe_pi["brake_distance_err_m"] <= 0.1 * open_loop["brake_distance_err_m"]
    for name in ("omega_wheelset_radps", "omega_roller_radps", "reference_speed_mps"):
        share = kf["valid_beyond_3sigma"][name]
        assert share is not None, f"{name} was never flagged valid"
        assert share <= 0.05, (name, share)


def test_the_pads_correction_is_scored_against_its_truth_and_covered() -> None:
    """The pads' friction rises 25 % towards standstill, untold: disturbance-kf's correction
    must hold that truth within its +-2 sigma (over the full sweep 0.998 at worst, never
    flagged valid: its sigma is about 0.08, above ``max_correction_std``)."""
    metrics = _wheelset_case().metrics["disturbance-kf"]
    assert metrics["coverage"]["pad_friction_correction"] >= 0.9
    if metrics["not_valid_share"]["pad_friction_correction"] < 1.0:  # said valid somewhere
        assert metrics["valid_max_err"]["pad_friction_correction"] <= 0.1


def test_a_friction_said_observable_is_within_the_friction_target() -> None:
    """Wherever a friction estimate is flagged valid (observable now) its mean error is at most
    0.02 (the friction target; ``max_mu_std`` is 0.02). Over the full sweep ekf-mu with the
    rig's load cells 0.004, without them 0.013, ekf-pe 0.012, disturbance-kf 0.015, pe-pi
    0.015 (``docs/sweep.md``)."""
    observed = 0
    for result in _all():
        for observer, metrics in result.metrics.items():
            error = metrics["mu_mae_observable"]
            observed += error is not None
            assert error is None or error <= 0.02, (observer, error, result.variation)
    assert observed  # somewhere a friction was said observable: the bound was put to the test


def test_a_wheel_load_it_is_not_told_keeps_ekf_mus_friction_from_being_said_observable() -> None:
    """The sweep's largest shortfall of load on a friction above 0.2: the wheels carry 0.86
    of the load ekf-mu is told, on a friction of 0.23-0.32. Without load cells the estimate
    reads the load as friction, 0.04 off over the run, a bias no innovation shows; it must
    never be flagged observable. (With the load
    taken as 2 sigma, 8.8 %, it was, and off by 0.034 there.) With the load cells it is
    observable part of the run, and within the target there."""
    variation = min(
        (
            v
            for v in variations("running-gear", 24, SEED)
            if v.parameters["mu_level"] + v.parameters["left_side_offset"] > 0.2
        ),
        key=lambda v: float(v.parameters["load_factor"]),
    )
    assert variation.parameters["load_factor"] < 0.87
    result = run_case(variation)
    unequipped = result.metrics[f"ekf-mu{UNEQUIPPED}"]
    assert unequipped["mu_mae_whole_run"] > 0.03
    assert unequipped["mu_mae_observable"] is None
    equipped = result.metrics["ekf-mu"]["mu_mae_observable"]
    assert equipped is not None and equipped <= 0.02


def test_a_wheel_that_grips_again_after_a_friction_rise_keeps_its_friction_unobservable() -> None:
    """Of sweep seed 2's drops that end while braking (10-16 s), the lowest on the left wheels:
    they slide at a drop's friction, 0.075, that rises to 0.137 within 50 ms. They grip
    again at the same force, and their speeds hardly show it. Without load cells a wheel
    that grips beyond its limit (``grip_sigmas``) says its friction is not observable (were
    it not for that rule, it would be said observable for 6-12 ms there, 0.044 off). With
    load cells the friction stays observable elsewhere in the run, within the target."""
    variation = min(
        (
            v
            for v in variations("running-gear", 6, 2)
            if v.parameters["track"] == "drop"
            and 10.0 < v.parameters["drop_at_s"] + v.parameters["drop_s"] < 16.0
        ),
        key=lambda v: float(v.parameters["drop_to"] + v.parameters["left_side_offset"]),
    )
    assert variation.parameters["drop_to"] + variation.parameters["left_side_offset"] < 0.1
    result = run_case(variation)
    unequipped = result.metrics[f"ekf-mu{UNEQUIPPED}"]["mu_mae_observable"]
    assert unequipped is None or unequipped <= 0.02
    equipped = result.metrics["ekf-mu"]["mu_mae_observable"]
    assert equipped is not None and equipped <= 0.02


@pytest.mark.parametrize("observer", ["robust-lmi", "mass-ekf"])
def test_the_vehicle_speed_is_never_valid_and_more_than_3_percent_off(observer: str) -> None:
    """Judged where the speed was flagged valid; robust-lmi, whose mass is not told, may
    never be, and then says so (mass-ekf is valid in these cases: the test below)."""
    for case in range(SUBSET["locomotive"]):
        metrics = _case("locomotive", case).metrics[observer]
        worst = metrics["valid_max_err_pct"]["vehicle_speed_mps"]
        if worst is None:
            assert metrics["not_valid_share"]["vehicle_speed_mps"] == 1.0
        else:
            assert worst <= 3.0


def test_mass_ekf_learns_a_mass_it_is_not_told_and_holds_the_speed_through_a_slide() -> None:
    """Two of the sweep's stop brakings from 40-80 km/h, the train's mass 0.8-1.2 of what
    the observer is told, that roll for 5 s before their low-adhesion stretch (if any): the
    vehicle speed is valid most of the way and then within 1.5 % (over the full sweep: within
    1.3 %; a slide from the first seconds leaves the mass unknown, and the speed not valid,
    for most of the stop)."""
    braking = [
        v
        for v in variations("locomotive", 6, SEED)
        if v.parameters["manoeuvre"] == "braking" and float(v.parameters.get("drop_at_s", 99)) > 5
    ][:2]
    assert braking
    for variation in braking:
        metrics = run_case(variation).metrics
        mass_ekf, robust = metrics["mass-ekf"], metrics["robust-lmi"]
        assert mass_ekf["valid_max_err_pct"]["vehicle_speed_mps"] <= 1.5, variation
        assert mass_ekf["not_valid_share"]["vehicle_speed_mps"] <= 0.5, variation
        assert mass_ekf["brake_distance_err_m"] < robust["brake_distance_err_m"], variation


def test_mass_ekfs_wheel_speed_is_covered_under_a_slide_protections_torque_cuts() -> None:
    """Past the design ranges (``railobs sweep --wide``): of the brakings onto a slippery
    stretch, the one with the noisiest encoder (~5x the ``Z`` the observer assumes), where a
    slide protection's torque steps move the sliding wheel's acceleration faster than the
    filter follows. The target is 1 % of the valid ticks beyond 3 sigma; over three wide
    seeds the worst case is 1.5 % (2.8 % before the wheel speed's sigma took in a torque
    step's acceleration over the filter's lag)."""
    slippery = [
        v
        for v in variations("locomotive", 24, SEED, WIDE)
        if v.parameters["manoeuvre"] == "braking" and v.parameters["track"] == "drop"
    ]
    assert len(slippery) >= 3
    noisiest = max(slippery, key=lambda v: float(v.parameters["noise_factor"]))
    assert float(noisiest.parameters["noise_factor"]) > 4
    metrics = run_case(noisiest).metrics["mass-ekf"]
    assert metrics["not_valid_share"]["omega_wheel_radps"] <= 0.2
    assert metrics["valid_beyond_3sigma"]["omega_wheel_radps"] <= 0.015
    assert metrics["coverage"]["omega_wheel_radps"] >= 0.9


def test_disturbance_kfs_speeds_are_covered_with_encoders_five_times_noisier() -> None:
    """Past the design ranges: the wheelset's noisiest encoders (~5x), 100 Hz samples under
    the observer's 500 Hz. The target is 1 % of the valid ticks beyond 3 sigma; over three wide
    seeds the noisiest case is at most 0.05 % (1.8 % of the wheelset's and 1.5 % of the
    roller's speeds before the filter took each sample once instead of at every step it was
    held over)."""
    wide = variations("braked-wheelset", 24, SEED, WIDE)
    assert len(wide) == 24
    noisiest = max(wide, key=lambda v: float(v.parameters["noise_factor"]))
    assert float(noisiest.parameters["noise_factor"]) > 4
    metrics = run_case(noisiest).metrics["disturbance-kf"]
    for name in ("omega_wheelset_radps", "omega_roller_radps"):
        assert metrics["not_valid_share"][name] <= 0.2, (name, metrics["not_valid_share"])
        assert metrics["valid_beyond_3sigma"][name] <= 0.005, (name, metrics)
        assert metrics["coverage"][name] >= 0.95, (name, metrics["coverage"])


def test_speeds_are_covered_by_their_published_two_sigma() -> None:
    """The coverage target, 90 %. Over the full sweep the worst are ekf-pe's wheels (92 %)
    and mass-ekf's wheel speed (96 %; 91 % before its sigma took in a torque step); 81 %, 86 %
    and 86 % before their sigmas looked only at new encoder samples (robust-lmi's, mass-ekf's
    consistency) and counted every offset of ekf-pe's innovations."""
    for result in _all():
        for observer, metrics in result.metrics.items():
            if observer in BASELINES:
                continue
            for name, coverage in metrics["coverage"].items():
                if name.endswith(("_radps", "_mps")):
                    assert coverage >= 0.9, (observer, name, coverage, result.variation)


@pytest.mark.parametrize("label", ["ekf-mu", f"ekf-mu{UNEQUIPPED}"])
def test_the_running_gears_default_meets_the_speed_and_coverage_targets(label: str) -> None:
    """ekf-mu, the gateway's default for the running gear, with and without the rig's load
    cells: speed RMS within 0.5 % and every estimate with a truth covered by its +-2 sigma
    90 % of the time (over the full sweep: speed RMS 0.49 % at worst, in a case with 3x the
    encoders' noise and one side's friction at 0.05; coverage >= 0.98 speeds, 0.99
    frictions and creep forces)."""
    for case in range(SUBSET["running-gear"]):
        metrics = _case("running-gear", case).metrics[label]
        assert metrics["speed_rms_rel_err_pct"] <= 0.5, (case, metrics["speed_rms_rel_err_pct"])
        for name, share in metrics["coverage"].items():
            assert share >= 0.9, (name, share, case)


def test_ekf_pes_friction_is_covered_by_its_published_two_sigma() -> None:
    """The coverage target, 90 %, met over the full sweep (worst 0.918). Before its sigma knew
    that the estimate returns to its belief, a belief 0.15 off was covered 34 % of a run."""
    for case in range(SUBSET["running-gear"]):
        coverage = _case("running-gear", case).metrics["ekf-pe"]["coverage"]
        for name, share in coverage.items():
            if name.startswith("mu_"):
                assert share >= 0.9, (name, share, case)


@pytest.mark.parametrize(("plant", "case"), [("running-gear", 0), ("running-gear", 1)])
def test_the_simulators_truth_is_within_its_stated_bound_of_radau(plant: str, case: int) -> None:
    """``docs/sweep.md``: speeds within 0.01 rad/s (m/s) RMS, creep forces within 0.5 % of the
    normal force RMS, of Radau at rtol 1e-7 on the same inputs."""
    variation = variations(plant, case + 1, SEED)[case]
    scenario = parse_scenario(variation.document, source=variation.document["scenario"]["name"])
    error = integration_error(scenario, simulate(scenario))
    assert error.within_bound, error


def test_the_utilised_adhesion_lies_below_the_true_friction_where_it_is_valid() -> None:
    """ "The friction is at least this": each contact's utilised adhesion below its true
    friction plus 2 sigma on at least 99 % of its valid ticks, in every case (the target is
    99.9 %; where it falls short, right after a sudden drop of friction while the creep force
    it divides is itself off: ``docs/uncertainty.md``)."""
    judged = 0
    for result in _all():
        for observer, metrics in result.metrics.items():
            held = {n: h for n, h in metrics["adhesion_bound_held"].items() if h is not None}
            judged += len(held)
            for name, share in held.items():
                assert share >= 0.99, (observer, name, share, result.variation)
    assert judged, "no utilised adhesion was ever flagged valid"
