"""Nothing is printed that the user did not cause: no third-party warning from ``import pimech``, a CLI
run on a model (textured or not), or a service start."""

from __future__ import annotations

import re
import subprocess
import sys

import httpx
import trimesh

from tests.support import coloured
from tests.support.servers import Server

#: How Python prints a warning (``file:line: SomeWarning: message``), whoever raised it.
PYTHON_WARNING = re.compile(r"\b\w*Warning: ")


def _quiet(args: list[str], tmp_path) -> str:
    run = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    return run.stderr


def test_import_and_a_cli_run_print_nothing(tmp_path):
    textured = coloured.box_one_face().obj_files(tmp_path)
    trimesh.creation.box((1, 2, 3)).export(tmp_path / "box.stl")
    assert _quiet(["-c", "import pimech, pimech.io; pimech.io.load('box.stl')"], tmp_path) == ""
    for model in (textured, tmp_path / "box.stl"):
        assert _quiet(["-m", "pimech.cli", "analyze", str(model), "--cache", "off"], tmp_path) == ""
    # Converting poses loads the compiled kernels (numba, its threading layer): still nothing.
    assert _quiet(["-c", "import pimech; pimech.load_kernels()"], tmp_path) == ""


def test_a_service_start_prints_no_warning(tmp_path):
    srv = Server(f"sqlite:///{tmp_path / 'c.sqlite3'}").start()
    try:
        assert httpx.get(srv.url + "/readyz", timeout=60).status_code in (200, 503)
    finally:
        srv.stop()
    text = srv.proc.stderr.read().decode()
    assert not [line for line in text.splitlines() if PYTHON_WARNING.search(line)], text
