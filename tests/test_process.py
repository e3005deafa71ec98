"""Process-wide settings: the collector's pause is shared by threads and restores what it found."""

import gc
import json
import os
import subprocess
import sys
import threading

import open3d
import pytest

from pimech.datasets.engine import LocalEngine
from pimech.process import collection_paused, limit_open3d
from tests.support.workers import open3d_threads_around_an_oracle


def test_collection_pause_restores_the_collector():
    assert gc.isenabled()
    with collection_paused():
        assert not gc.isenabled()
        with collection_paused():
            assert not gc.isenabled()
        assert not gc.isenabled()  # the outer pause still holds
    assert gc.isenabled()
    gc.disable()
    try:
        with collection_paused():
            assert not gc.isenabled()
        assert not gc.isenabled()  # off before: left off
    finally:
        gc.enable()


def test_collection_pause_ends_with_the_last_thread():
    inside, leave = threading.Event(), threading.Event()
    states = []

    def hold():
        with collection_paused():
            inside.set()
            leave.wait(10)

    other = threading.Thread(target=hold)
    other.start()
    assert inside.wait(10)
    with collection_paused():
        pass
    states.append(gc.isenabled())  # this thread is done, the other still converts
    leave.set()
    other.join(10)
    states.append(gc.isenabled())
    assert states == [False, True]


def _open3d_threads_in_a_worker(jobs: int) -> list[tuple[int, int]]:
    """Open3D's thread limit in each of ``jobs`` local workers, before and after a surface oracle."""
    engine = LocalEngine(jobs)
    try:
        return [result for _, result, error in engine.map_unordered(open3d_threads_around_an_oracle,
                                                                    [(i, ()) for i in range(jobs)])
                if error is None]
    finally:
        engine.close()


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one core: every pool already has one thread")
def test_workers_bound_open3d_to_their_share_of_the_cores():
    # OMP_NUM_THREADS does not reach Open3D's pool (oneTBB): unbounded, two workers each run
    # their queries on every core and oversubscribe the machine.
    cores = os.cpu_count() or 1
    found = _open3d_threads_in_a_worker(2)
    assert len(found) == 2
    for before, after in found:
        assert before == cores  # a fresh worker: Open3D's own default
        assert after == max(1, cores // 2)


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one core: every pool already has one thread")
def test_open3d_follows_omp_num_threads_only_when_it_is_one_number(monkeypatch):
    cores = os.cpu_count() or 1
    monkeypatch.setenv("OMP_NUM_THREADS", "4,2")  # OpenMP's per-level list: not ours to read
    limit_open3d(open3d)
    assert open3d.utility.get_max_threads() == cores
    try:
        monkeypatch.setenv("OMP_NUM_THREADS", "1")
        limit_open3d(open3d)
        assert open3d.utility.get_max_threads() == 1
    finally:
        open3d.utility.set_max_threads(0)  # this test process's default again
    assert open3d.utility.get_max_threads() == cores


FREED_RSS = """
import sys
from pimech.process import keep_heap
kept = keep_heap() if sys.argv[1] == "kept" else None

def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096

block = b"x" * (40 << 20)  # every page touched
before = rss()
del block
print(kept, before - rss())
"""


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="reads /proc")
def test_a_pimech_process_keeps_the_pages_of_a_large_block_it_freed():
    """A 40 MB block freed stays in a pimech process's heap for the next body or table (by
    default glibc maps such a block to itself and unmaps it on free)."""
    def freed(mode: str) -> tuple[str, int]:
        out = subprocess.run([sys.executable, "-c", FREED_RSS, mode], capture_output=True, text=True, check=True)
        kept, released = out.stdout.split()
        return kept, int(released)

    kept, released = freed("kept")
    if kept != "True":
        pytest.skip("this C library has no mallopt (not glibc)")
    assert released < 4 << 20
    assert freed("default")[1] > 36 << 20  # what the setting changes: the pages go back by default


WARM_PROBE = """
import json, sys
from pimech.datasets.engine import ANALYSIS_PRELOAD, LocalEngine
from tests.support.probe import WARM_MODULES, imported
engine = LocalEngine(2, ANALYSIS_PRELOAD if sys.argv[1] == "warm" else ())
try:
    found = [r for _, r, e in engine.map_unordered(imported, [(i, (WARM_MODULES,)) for i in range(4)])]
finally:
    engine.close()
print(json.dumps(found))
"""


@pytest.mark.parametrize("start", ["warm", "cold"])
def test_local_workers_start_with_the_analysis_imported_once_for_all(start):
    """In a fresh process (one fork server per process): warm workers hold the analysis, and not
    Open3D's Plotly drawing, before their first task; workers without a preload hold neither."""
    done = subprocess.run([sys.executable, "-c", WARM_PROBE, start], capture_output=True, text=True, timeout=300,
                          cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout)
    assert len(found) == 4
    for modules in found:
        assert modules == {name: start == "warm" and name != "dash" for name in modules}


LAZY_DRAWING = """
import sys
if sys.argv[1] == "open3d first":
    import open3d
from pimech._open3d import load_open3d
o3d = load_open3d()
print(int("dash" in sys.modules))
figure = o3d.visualization.get_plotly_fig([o3d.geometry.TriangleMesh.create_box()])
print(type(figure).__name__, int("dash" in sys.modules))
"""


@pytest.mark.parametrize("order", ["pimech first", "open3d first"])
def test_open3d_loads_without_dash_and_still_draws_with_plotly(order):
    done = subprocess.run([sys.executable, "-c", LAZY_DRAWING, order], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    loaded_first, drawn = done.stdout.split("\n")[:2]
    assert loaded_first == ("1" if order == "open3d first" else "0")
    assert drawn == "Figure 1"
