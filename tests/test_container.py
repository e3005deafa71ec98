"""The container image, built and run for real: ``scripts/container.sh test``.

Docker when its daemon answers, else Podman (the test command installs it and
debootstrap); two replicas of the image share the Redis on 127.0.0.1 (db 13).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from pimech_service.core.config import Settings
from pimech_service.healthcheck import main as healthcheck_main
from pimech_service.healthcheck import probe_url
from tests.support.servers import free_port

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "container.sh"


def _engine() -> str | None:
    docker = shutil.which("docker")
    if docker and subprocess.run([docker, "info"], capture_output=True).returncode == 0:
        return "docker"
    return "podman" if shutil.which("podman") else None


@pytest.mark.parametrize(("host", "url"), [
    ("0.0.0.0", "http://127.0.0.1:18000/readyz"),
    ("::", "http://[::1]:18000/readyz"),
    ("10.1.2.3", "http://10.1.2.3:18000/readyz"),
])
def test_the_probe_follows_the_served_address(host: str, url: str) -> None:
    assert probe_url(Settings(host=host, port=18000)) == url


def test_the_probe_fails_where_nothing_listens(monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    port = free_port()
    monkeypatch.setenv("PIMECH_HOST", "127.0.0.1")
    monkeypatch.setenv("PIMECH_PORT", str(port))
    assert healthcheck_main() == 1
    assert f"127.0.0.1:{port}/readyz" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["bogus"], ["build", "--frobnicate"], ["build", "--ca-bundle", "/nonexistent.crt"]])
def test_bad_arguments_exit_2_with_one_line(argv: list[str]) -> None:
    if _engine() is None:
        pytest.skip("neither a Docker daemon nor Podman is installed")
    done = subprocess.run(["bash", str(SCRIPT), *argv], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("container.sh: ")


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_two_replicas_share_redis_run_unprivileged_and_stop_on_sigterm() -> None:
    if _engine() is None:
        pytest.skip("neither a Docker daemon nor Podman is installed (apt-get install podman runc debootstrap)")
    done = subprocess.run(["bash", str(SCRIPT), "test"], capture_output=True, text=True, timeout=1150, cwd=ROOT)
    log = done.stderr[-4000:]
    assert done.returncode == 0, log
    # What the script checked, each on its own line.
    for line in ("upload: 201 on A, 200 from the shared Redis cache on B", "Plotly bundle is served", "not root",
                 "health check probes PIMECH_PORT", "no CA bundle, sources or package lists",
                 "stopped cleanly", "test passed"):
        assert line in done.stderr, log
