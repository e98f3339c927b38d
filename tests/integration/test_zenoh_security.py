"""The worked example of docs/zenoh-security.md, run as a user would: mutual TLS and access
control on loopback, with certificates made for the test.

A gateway takes only links whose certificate its CA signed, and lets the holders of a
"monitor" certificate subscribe and ask, never publish. Its monitor sees the estimates;
a monitor with another name's certificate sees nothing; one without a certificate cannot
link at all; a peer with the monitor's own certificate cannot put a forged status.
"""

import contextlib
import json
import shutil
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import zenoh
from dashboard_state import dashboard_state
from waiting import until

from railobs_gateway.config import GatewayConfig
from railobs_gateway.zenoh_session import session_config

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "docs" / "zenoh-security"
BIN = Path(sys.executable).parent
DEFAULT_OBSERVER = GatewayConfig().observers[0].name
PORT = 17495
HEALTH_ATTEMPTS = 60
MONITOR_S = "4"


def _example(folder: Path) -> str:
    """The example copied into ``folder`` on the test's port, with trial certificates; and
    the derived monitor configurations (another name's certificate, none)."""
    shutil.copytree(EXAMPLE, folder, dirs_exist_ok=True)
    config = folder / "gateway.toml"
    config.write_text(config.read_text().replace("7448", str(PORT)))
    certificates = [sys.executable, str(ROOT / "scripts" / "zenoh-trial-certs.py"), "certs"]
    subprocess.run([*certificates, "gateway", "monitor", "intruder"], cwd=folder, check=True)
    monitor = (folder / "monitor-zenoh.json5").read_text()
    (folder / "intruder-zenoh.json5").write_text(monitor.replace("monitor.", "intruder."))
    no_certificate = "\n".join(line for line in monitor.splitlines() if "connect_" not in line)
    (folder / "nocert-zenoh.json5").write_text(no_certificate)
    return f"tls/127.0.0.1:{PORT}"


@contextlib.contextmanager
def _gateway(folder: Path) -> Iterator[None]:
    """The gateway of ``folder/gateway.toml``, from when it answers its health check (its
    session is up) until the block ends; then it must stop cleanly."""
    gateway = subprocess.Popen(
        [str(BIN / "railobs-gateway"), "--config", "gateway.toml", "--duration", "60"],
        cwd=folder, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        health = [str(BIN / "railobs-gateway"), "health", "--config", "gateway.toml"]
        for _ in range(HEALTH_ATTEMPTS):
            checked = subprocess.run(health, cwd=folder, capture_output=True, text=True)
            if checked.returncode == 0:
                break
        assert checked.returncode == 0, checked.stderr
        yield
    finally:
        gateway.terminate()
        _, said = gateway.communicate(timeout=60)
    assert gateway.returncode == 0, said


def _recorded(folder: Path, who: str) -> list[dict]:  # type: ignore[type-arg]
    """What monitor ``who`` recorded."""
    return [json.loads(line) for line in (folder / f"{who}.jsonl").read_text().splitlines()]


def _monitor(folder: Path, who: str, endpoint: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [str(BIN / "railobs-gateway"), "monitor", "--mode", "client", "--connect", endpoint,
         "--zenoh-config", f"{who}-zenoh.json5", "--duration", MONITOR_S, "--quiet",
         "--record", f"{who}.jsonl"],
        cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _forge(folder: Path, endpoint: str, stop: threading.Event, puts: list[str]) -> None:
    """Put forged statuses with the monitor's certificate until ``stop``, listing each."""
    monitor = (folder / "monitor-zenoh.json5").read_text()
    forger_file = folder / "forger-zenoh.json5"  # this process's working folder is not theirs
    forger_file.write_text(monitor.replace('"certs/', f'"{folder}/certs/'))
    config = session_config("client", [], [endpoint], False, str(forger_file))
    forged = json.dumps({"primary": "forged", "stale_inputs": [], "counters": {}, "loop": {}})
    with zenoh.open(config) as session:
        while not stop.wait(0.05):
            for key in ("railobs/rig/gear1/status", "railobs/ghost/gear1/status"):
                session.put(key, forged)
                puts.append(key)


def test_only_the_certified_watcher_in_the_acl_receives_and_nobody_may_publish(
    tmp_path: Path,
) -> None:
    endpoint = _example(tmp_path)
    with _gateway(tmp_path):  # up once it answers its health check over mutual TLS
        stop = threading.Event()
        forged: list[str] = []
        forger = threading.Thread(target=_forge, args=(tmp_path, endpoint, stop, forged))
        forger.start()
        monitors = {who: _monitor(tmp_path, who, endpoint) for who in ("monitor", "intruder",
                                                                        "nocert")}  # fmt: skip
        outcomes = {who: (process.wait(timeout=120), process.communicate()[1])
                    for who, process in monitors.items()}  # fmt: skip
        stop.set()
        forger.join()

    status, said = outcomes["monitor"]
    assert status == 0, said
    seen = _recorded(tmp_path, "monitor")
    keys = {sample["key"] for sample in seen}
    assert keys == {f"railobs/rig/gear1/est/{DEFAULT_OBSERVER}", "railobs/rig/gear1/status"}, keys
    assert all(sample["live"] for sample in seen)  # under the gateway's liveliness token
    statuses = [s["payload"] for s in seen if s["key"].endswith("/status")]
    assert statuses and all(payload["primary"] == DEFAULT_OBSERVER for payload in statuses)

    status, said = outcomes["intruder"]  # a certificate the CA signed, a name the ACL lacks
    assert status == 0, said
    assert (tmp_path / "intruder.jsonl").read_text() == ""

    status, said = outcomes["nocert"]  # mutual TLS: no certificate, no link
    assert status == 2 and "cannot open a client Zenoh session" in said, said
    assert "Traceback" not in said
    assert (tmp_path / "nocert.jsonl").read_text() == ""
    assert len(forged) > 10  # the forger linked and put, and the gateway dropped every put


def _dashboard(folder: Path, who: str, endpoint: str) -> tuple[subprocess.Popen[str], str]:
    """A dashboard with ``who``'s certificate, and the address it serves."""
    dashboard = subprocess.Popen(
        [str(BIN / "railobs-gateway"), "dashboard", "--mode", "client", "--connect", endpoint,
         "--zenoh-config", f"{who}-zenoh.json5", "--port", "0", "--duration", "60"],
        cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert dashboard.stdout is not None
    return dashboard, dashboard.stdout.readline().split()[1]


def test_the_dashboard_sees_the_gateway_with_the_monitors_certificate_and_not_with_another(
    tmp_path: Path,
) -> None:
    endpoint = _example(tmp_path)
    with _gateway(tmp_path):
        (watcher, watcher_url), (intruder, intruder_url) = (
            _dashboard(tmp_path, who, endpoint) for who in ("monitor", "intruder")
        )
        try:
            base = "railobs/rig/gear1"
            seen = until(
                lambda: (
                    dashboard_state(watcher_url)["gateways"].get(base, {}).get("samples", 0) > 10
                )
            )
            watched = dashboard_state(watcher_url)["gateways"][base]
            intruded = dashboard_state(intruder_url)  # as long after its start as the watcher's
        finally:
            for dashboard in (watcher, intruder):
                dashboard.terminate()
                dashboard.communicate(timeout=60)
    assert seen and watched["state"] == "live"
    assert watched["observers"][DEFAULT_OBSERVER]["points"]
    assert intruded["gateways"] == {} and intruded["taken"] == 0
    assert watcher.returncode == 0 and intruder.returncode == 0


def _usrpwd(folder: Path, user: str, password: str, *, dictionary: bool = False) -> str:
    """A Zenoh configuration file with ``transport.auth.usrpwd``: the listener's also names
    the dictionary of who may link (``user:password`` lines, readable by it alone)."""
    table = {"user": user, "password": password}
    if dictionary:
        credentials = folder / "credentials.txt"
        credentials.write_text("gateway:gateway-secret\nmonitor:monitor-secret\n")
        credentials.chmod(0o600)
        table["dictionary_file"] = str(credentials)
    path = folder / f"{user}-{password}.json5"
    path.write_text(json.dumps({"transport": {"auth": {"usrpwd": table}}}))
    return path.name


def test_user_and_password_authentication_admits_only_who_the_dictionary_names(
    tmp_path: Path,
) -> None:
    """``transport.auth.usrpwd`` through ``zenoh.config_file`` (docs/zenoh-security.md): a
    monitor with a password the gateway's dictionary holds gets the estimates; one with a
    wrong password cannot link (exit 2, named)."""
    endpoint = f"tcp/127.0.0.1:{PORT + 1}"
    gateway_file = _usrpwd(tmp_path, "gateway", "gateway-secret", dictionary=True)
    (tmp_path / "gateway.toml").write_text(
        '[bus]\ninterface = "virtual"\nchannel = "zenoh-usrpwd"\n'
        f'[zenoh]\nmode = "peer"\nlisten = ["{endpoint}"]\nconfig_file = "{gateway_file}"\n'
    )
    outcomes = {}
    with _gateway(tmp_path):  # its health check links with its own name and password
        for who, password in (("monitor", "monitor-secret"), ("liar", "guessed")):
            name = _usrpwd(tmp_path, "monitor", password)
            (tmp_path / f"{who}-zenoh.json5").write_text((tmp_path / name).read_text())
            process = _monitor(tmp_path, who, endpoint)
            outcomes[who] = (process.wait(timeout=120), process.communicate()[1])

    status, said = outcomes["monitor"]
    assert status == 0, said
    assert {sample["key"] for sample in _recorded(tmp_path, "monitor")} >= {
        "railobs/rig/gear1/status"
    }

    status, said = outcomes["liar"]
    assert status == 2 and "cannot open a client Zenoh session" in said, said
    assert "Traceback" not in said
    assert (tmp_path / "liar.jsonl").read_text() == ""
