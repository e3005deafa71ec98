"""The fuzz targets' regression inputs, and the fuzzer itself.

Every input kept under ``tests/fuzz/<target>/`` (seeds, the known bombs, and each minimised finding
of ``python -m benchmarks.fuzz --record``) must raise nothing but the errors pimech promises for bad
input; a finding fixed stays fixed.
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from tests.support import fuzz

INPUTS = sorted((p.parent.name, p.name) for p in fuzz.CORPUS.glob("*/*"))


def test_every_target_has_inputs_and_every_input_folder_a_target():
    folders = {p.name for p in fuzz.CORPUS.iterdir() if p.is_dir()}
    assert folders == set(fuzz.TARGETS)


#: What a kept input (at most 64 KiB) may cost: the fuzzer's findings include allocations past its
#: 1 GiB ceiling (a PCD header without SIZE), which this bound, far below it, catches again.
KEPT_INPUT_MEMORY = "128 MB"


@pytest.mark.limit_memory(KEPT_INPUT_MEMORY)
@pytest.mark.parametrize(("target", "name"), INPUTS, ids=[f"{t}/{n}" for t, n in INPUTS])
def test_a_kept_input_raises_only_what_bad_input_may(target, name):
    data = (fuzz.CORPUS / target / name).read_bytes()
    found = fuzz.finding(target, data)
    assert found is None, f"{fuzz.signature(found)}: {found}"


def test_a_finding_is_minimised_to_what_still_raises_it(monkeypatch):
    def reader(data: bytes) -> None:
        if b"XY" in data:
            raise IndexError("the bug")
        raise fuzz.PimechError("fuzz", "bad input")

    monkeypatch.setitem(fuzz.TARGETS, "toy", reader)
    data = b"a" * 300 + b"XY" + b"b" * 200
    kind = fuzz.signature(fuzz.finding("toy", data))
    assert kind.startswith("IndexError at test_fuzz.py:")
    assert fuzz.minimise("toy", data, kind) == b"XY"
    assert fuzz.finding("toy", b"ab") is None  # an expected error is no finding


def test_the_fuzzer_runs_a_target_and_says_what_it_covered():
    out = subprocess.run([sys.executable, "-m", "benchmarks.fuzz", "off", "--seconds", "4"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    row = next(line for line in out.stdout.splitlines() if line.startswith("off "))
    _, execs, _, cov, ft, _, findings = (float(x) for x in row.split()[1:])
    assert execs > 0 and cov > 0 and ft >= cov and findings == 0, out.stdout
    assert re.search(r"^target\s+seconds\s+execs", out.stdout, re.MULTILINE)
