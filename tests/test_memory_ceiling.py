"""The memory ceiling of the CLI's analysing commands (``--max-memory-mb``), enforced by the OS.

Sizes come from the memory model (docs/conventions.md §8: about 330 MB of interpreter and libraries,
~320 bytes a triangle at peak): a 4M-triangle model needs some 1.6 GB, far above a 600 MB ceiling,
a box needs nothing beyond the interpreter, far below it.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from pimech.process import default_ceiling_mb, machine_memory_mb
from tests.support import shapes

CEILING_MB = 600


@pytest.fixture(scope="module")
def big_model(tmp_path_factory):
    path = tmp_path_factory.mktemp("big") / "torus.ply"
    path.write_bytes(shapes.binary_ply(*shapes.bumpy_torus(4_000_000)))
    return path


def _pimech(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pimech.cli", *args], capture_output=True, text=True, timeout=300)


def test_a_model_past_the_ceiling_is_one_line_and_exit_2_and_a_small_one_is_analysed(big_model, tmp_path):
    out = _pimech("analyze", str(big_model), "--cache", "off", "--max-memory-mb", str(CEILING_MB))
    assert out.returncode == 2, out.stderr[-2000:]
    assert out.stderr == f"pimech: {big_model}: needs more memory than --max-memory-mb {CEILING_MB} allows\n"
    small = tmp_path / "box.ply"
    small.write_bytes(shapes.binary_ply(*shapes.box()))
    ok = _pimech("analyze", str(small), "--cache", "off", "--max-memory-mb", str(CEILING_MB))
    assert ok.returncode == 0 and "symmetry   D2" in ok.stdout, ok.stderr


def test_a_batch_lists_the_model_past_the_ceiling_and_analyses_the_others(big_model, tmp_path):
    models = tmp_path / "models"
    models.mkdir()
    (models / "obj_000001.ply").write_bytes(big_model.read_bytes())
    (models / "obj_000002.ply").write_bytes(shapes.binary_ply(*shapes.box()))
    out = _pimech("models-info", str(models), "--cache", "off", "--jobs", "2", "--keep-going",
                  "--max-memory-mb", str(CEILING_MB), "--output", str(tmp_path / "info.json"))
    assert out.returncode == 1, out.stderr[-2000:]
    assert f"obj_000001.ply: needs more memory than the ceiling of {CEILING_MB} MB" in out.stderr
    assert '"2"' in (tmp_path / "info.json").read_text()


def test_a_ceiling_that_is_not_positive_is_a_usage_error():
    out = _pimech("analyze", "model.ply", "--max-memory-mb", "0")
    assert out.returncode == 2 and out.stderr == "pimech: --max-memory-mb: must be a positive number of MB, not 0\n"


def test_the_default_ceilings_share_the_machine():
    machine = machine_memory_mb()
    for processes in (1, 2, 4):
        share = default_ceiling_mb(processes, reserved_mb=1024)
        assert processes * share + 1024 <= machine or share == 512


def test_the_ceiling_refuses_an_allocation_past_it_and_holds_the_processes_started_after_it():
    code = ("import subprocess, sys, numpy; from pimech.process import limit_memory, memory_limit_mb\n"
            "before = memory_limit_mb(); limit_memory(None); assert memory_limit_mb() == before\n"
            "limit_memory(700); assert memory_limit_mb() == 700\n"
            "try:\n    numpy.ones(10**9)\nexcept MemoryError:\n    print('refused')\n"
            "child = 'from pimech.process import memory_limit_mb; print(memory_limit_mb())'\n"
            "print(subprocess.run([sys.executable, '-c', child], capture_output=True, text=True).stdout.strip())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout == "refused\n700.0\n", out.stderr
