"""The commands as a user runs them: real processes, exit codes, files and messages."""

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from railobs.parameters import bundled_path
from railobs.runfile import load_run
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
