"""The commands as a user runs them: real processes, exit codes, files and messages."""

import json
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from railobs.parameters import bundled_path
from railobs.runfile import load_run
from railobs_sim.reference import FORCE_RMS_SHARE_BOUND, SPEED_RMS_BOUND
from railobs_sim.scenario import bundled_scenarios

BIN = Path(sys.executable).parent


def _command(name: str, *args: str) -> subprocess.CompletedProcess[str]:
    executable = shutil.which(name, path=str(BIN)) or shutil.which(name)
    assert executable, f"{name} is not installed"
    return subprocess.run(
        [executable, *args], capture_output=True, text=True, timeout=300, check=False
    )


def test_simulate_and_plot_a_shipped_scenario(tmp_path: Path) -> None:
    run_file, figure = tmp_path / "out" / "run.npz", tmp_path / "fig.png"
    done = _command(
        "railobs-sim", "run", "paper1-case1", "-o", str(run_file), "--plot", str(figure)
    )
    assert done.returncode == 0, done.stderr
    assert re.search(
        r"paper1-case1: 18\.00 s simulated in [\d.]+ s \(\d+x real time\)", done.stdout
    )
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert load_run(run_file).meta["scenario"] == "paper1-case1"


def test_a_broken_scenario_is_a_clear_error_not_a_traceback(tmp_path: Path) -> None:
    text = bundled_scenarios()["paper2-dry-80"].read_text(encoding="utf-8")
    broken = tmp_path / "broken.toml"
    broken.write_text(
        text.replace("[initial]\nspeed_mps", "[initial]\nspeed_kmh"), encoding="utf-8"
    )
    done = _command("railobs-sim", "run", str(broken), "-o", str(tmp_path / "run.npz"))
    assert done.returncode == 2
    assert f"{broken}: initial.speed_kmh: unknown key; did you mean 'speed_mps'?" in done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "run.npz").exists()


def test_check_every_shipped_scenario() -> None:
    done = _command("railobs-sim", "check", *[str(p) for p in bundled_scenarios().values()])
    assert done.returncode == 0, done.stderr
    assert done.stdout.count(": ok (") == len(bundled_scenarios())


def test_fit_lugre_reproduces_the_shipped_parameters(tmp_path: Path) -> None:
    output = tmp_path / "lugre.toml"
    done = _command("railobs", "fit-lugre", "-o", str(output))
    assert done.returncode == 0, done.stderr
    residual = float(re.search(r"RMS residual ([\d.]+)", done.stdout).group(1))  # type: ignore[union-attr]
    assert 0 < residual < 0.06
    fitted = tomllib.loads(output.read_text(encoding="utf-8"))["friction"]
    with bundled_path("locomotive").open("rb") as handle:
        shipped = tomllib.load(handle)["friction"]
    for key in ("sigma0_per_m", "sigma2_s_per_m", "stribeck_velocity_mps", "stribeck_exponent"):
        assert fitted[key]["value"] == pytest.approx(shipped[key]["value"], rel=1e-4), key


METRIC_KEYS = {
    "observer",
    "scenario",
    "speed_rms_rel_err_pct",
    "mu_mae",
    "mu_max_err",
    "creep_force_err_norm",
    "brake_distance_err_m",
    "brake_distance_err_pct",
    "vehicle_speed_max_err_kmh",
    "vehicle_speed_max_err_pct",
    "mu_mae_whole_run",
    "mu_mae_observable",
    "coverage",
    "not_valid_share",
    "valid_max_err",
    "valid_max_err_pct",
    "valid_beyond_3sigma",
    "adhesion_bound_held",
    "finite",
}


def test_eval_of_a_run_file_equals_eval_of_its_scenario(tmp_path: Path) -> None:
    import json

    run_file = tmp_path / "run.npz"
    assert (
        _command("railobs-sim", "run", "paper2-wet-80", "-q", "-o", str(run_file)).returncode == 0
    )
    from_file = _command("railobs", "eval", str(run_file), "--observer", "pe-pi", "--json")
    from_scenario = _command("railobs", "eval", "paper2-wet-80", "--observer", "pe-pi", "--json")
    assert from_file.returncode == 0, from_file.stderr
    metrics = json.loads(from_file.stdout)
    assert set(metrics) == METRIC_KEYS
    assert metrics == json.loads(from_scenario.stdout)
    assert metrics["finite"] is True and metrics["brake_distance_err_m"] < 1.0


def test_eval_refuses_an_observer_of_another_plant() -> None:
    done = _command("railobs", "eval", "paper1-case1", "--observer", "robust-lmi")
    assert done.returncode == 2
    assert "robust-lmi' observes locomotive, not 'running-gear'" in done.stderr
    assert "Traceback" not in done.stderr


def test_a_tuned_file_is_accepted_by_eval(tmp_path: Path) -> None:
    tuned = tmp_path / "tuned.toml"
    done = _command(
        "railobs",
        "tune",
        "paper2-dry-80",
        "--observer",
        "disturbance-kf",
        "-o",
        str(tuned),
        "--evaluations",
        "3",
    )
    assert done.returncode == 0, done.stderr
    assert "worst-case objective" in done.stdout
    evaluated = _command(
        "railobs",
        "eval",
        "paper2-dry-80",
        "--observer",
        "disturbance-kf",
        "--tuning",
        str(tuned),
        "--json",
    )
    assert evaluated.returncode == 0, evaluated.stderr
    wrong = _command(
        "railobs", "eval", "paper2-dry-80", "--observer", "pe-pi", "--tuning", str(tuned)
    )
    assert wrong.returncode == 2 and "tuned for 'disturbance-kf'" in wrong.stderr


def test_synth_prints_gamma_and_its_verification(tmp_path: Path) -> None:
    output = tmp_path / "estimator.toml"
    done = _command("railobs", "synth", "robust-lmi", "-o", str(output))
    assert done.returncode == 0, done.stderr
    assert re.search(r"gamma = [\d.e-]+", done.stdout)
    assert "verification on 201 values of delta in [0, 50]: stable True" in done.stdout
    assert "<= gamma" in done.stdout and output.exists()
    tuned = tmp_path / "use.toml"
    tuned.write_text(
        f'observer = "robust-lmi"\n[tuning]\nestimator_file = "{output}"\n', encoding="utf-8"
    )
    evaluated = _command(
        "railobs",
        "eval",
        "paper3-case2",
        "--observer",
        "robust-lmi",
        "--tuning",
        str(tuned),
        "--json",
    )
    assert evaluated.returncode == 0, evaluated.stderr


def test_the_sweep_checks_each_cases_truth_against_radau(tmp_path: Path) -> None:
    """One variation of the running gear, its observers scored and its simulated truth held to
    Radau's: the figures reach the JSON and the page, beside the stated bound."""
    cases, page = tmp_path / "cases.json", tmp_path / "sweep.md"
    done = _command(
        "railobs", "sweep", "--plant", "running-gear", "--cases", "1", "--jobs", "1",
        "--radau", "--json", str(cases), "--markdown", str(page),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    (case,) = json.loads(cases.read_text(encoding="utf-8"))
    integration = case["integration"]
    assert 0 < integration["speed_rms"] <= SPEED_RMS_BOUND
    assert 0 < integration["force_rms_share"] <= FORCE_RMS_SHARE_BOUND
    assert integration["speed_max"] >= integration["speed_rms"]
    text = page.read_text(encoding="utf-8")
    assert "within the stated bound in 1 of 1 cases" in text
    assert f"| speeds, RMS (rad/s, m/s) | {integration['speed_rms']:.3g} |" in text
    assert set(case["metrics"]) == {"ekf-pe", "ekf-mu", "ekf-mu (no load cells)", "open-loop"}
