"""What a user pays per call, each next to its floor measured in the same run (issue #24):

* the pose pipeline in process (Arrow bytes in, canonicalise, Arrow bytes out) against one
  batched numpy matmul of the same rotations;
* the same over HTTP (client side, loopback) against the pipeline in process;
* a JSON body of as many poses read into pose arrays, against msgspec's own typed decode (a
  ``Struct`` per record) into the same arrays, and JSON over HTTP against its floor: Arrow over
  HTTP plus that decode and orjson's write of the answer (JSON cannot be faster than its own
  decode);
* the command line's start (``pimech --help``, a subcommand's ``--help``, ``pimech poses`` on a
  cached report with one pose) against an empty interpreter, by a whole-process timer;
* ``bop convert`` (models already in the cache) against msgspec's parse of the same files,
  one at a time;
* ``models-info`` with 2 local workers, and on a 2-worker Dask cluster, against 1 worker.

    python -m benchmarks.e2e [--poses 100000] [--repeats 5] [--records 300000] [--models 24] [--calls-only]

Each line prints the measured seconds, the floor, their ratio and the target of the issue.
(Run as a module from the repository root.)
"""

from __future__ import annotations

import argparse
import hashlib
import http.client
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from itertools import chain
from operator import attrgetter
from pathlib import Path

import httpx
import msgspec
import numpy as np
import orjson
import pyarrow as pa
from scipy.spatial.transform import Rotation

from benchmarks.canonicalize import best_of
from benchmarks.datasets import dask_cluster, run_cli
from benchmarks.service import start_server
from pimech import poseio
from pimech.analysis import analyze
from pimech.client import poses_stream
from pimech.datasets.engine import ANALYSIS_PRELOAD
from pimech.poseio import records as json_records
from pimech.process import collection_paused, keep_heap
from pimech.report import Report
from tests.support import shapes
from tests.support.bop_dataset import write_dataset
from tests.support.formats import write_mesh
from tests.support.servers import free_port, ply_bytes

ROOT = Path(__file__).resolve().parent.parent
ARROW = poseio.POSE_FORMATS["arrow-stream"]


def line(what: str, seconds: float, floor_name: str, floor: float, target: float | None,
         limit_s: float | None = None) -> None:
    """One measurement next to its floor; the target is a ratio, or a wall time (``limit_s``)."""
    ratio = seconds / floor
    if limit_s is not None:
        verdict = f"  target <= {limit_s:g} s: " + ("met" if seconds <= limit_s else "NOT met")
    elif target is not None:
        verdict = f"  target <= {target:.3g}x: " + ("met" if ratio <= target else "NOT met")
    else:
        verdict = ""
    print(f"{what:<52} {seconds * 1e3:9.1f} ms   {floor_name:<28} {floor * 1e3:8.1f} ms   {ratio:6.2f}x{verdict}")


def poses(n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    return Rotation.random(n, random_state=rng).as_matrix(), rng.normal(size=(n, 3)) * 300


def in_process(report: Report, body: bytes) -> bytes:
    table = poseio.read_bytes(body, ARROW)
    update = poseio.convert_table(table, report, "canonicalize")
    return poseio.write_as(table, update, ARROW)


def pipeline(report: Report, n: int, repeats: int) -> float:
    r, t = poses(n)
    other = Rotation.random(random_state=np.random.default_rng(1)).as_matrix()
    floor = best_of(lambda: np.matmul(r, other), repeats)
    body = poses_stream(r, t)
    poseio.load_kernels()  # a long-lived process, as the service is: the compiled conversions loaded
    in_process(report, body)  # and warm
    took = best_of(lambda: in_process(report, body), repeats)
    line(f"{n} poses Arrow -> canonicalize -> Arrow, in process", took, "one batch matmul", floor, 2.0)
    return took


class _Record(msgspec.Struct, gc=False):
    """A pose record as msgspec's typed decoder reads it fastest: the JSON floor."""

    cam_R_m2c: list[float]
    cam_t_m2c: list[float]


class _Body(msgspec.Struct, gc=False):
    poses: list[_Record]


_BODY = msgspec.json.Decoder(_Body)


def typed_decode(body: bytes) -> tuple[np.ndarray, np.ndarray]:
    """msgspec's typed decode of a ``{"poses": [...]}`` body into the pose arrays: the floor of
    any JSON reader of it."""
    recs = _BODY.decode(body).poses
    n = len(recs)
    return (np.fromiter(chain.from_iterable(map(attrgetter("cam_R_m2c"), recs)), np.float64, 9 * n),
            np.fromiter(chain.from_iterable(map(attrgetter("cam_t_m2c"), recs)), np.float64, 3 * n))


def json_read(body: bytes) -> None:
    table = json_records.read(body, "", poseio.Limits(poses=10**7))
    table.poses(np.ones(table.size, dtype=bool))


def json_body(n: int) -> bytes:
    r, t = poses(n)
    return json.dumps({"poses": [{"cam_R_m2c": a.tolist(), "cam_t_m2c": b.tolist()}
                                 for a, b in zip(r.reshape(-1, 9), t, strict=True)]}).encode()


def best_of_both(measured: Callable[[], object], floor: Callable[[], object], repeats: int) -> tuple[float, float]:
    """The best times of ``measured`` and ``floor``, run in turn: this machine's speed drifts by a
    third within seconds, and a floor timed in a block of its own lands in another phase."""
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(repeats):
        for fn, out in ((floor, times[1]), (measured, times[0])):
            start = time.perf_counter()
            fn()
            out.append(time.perf_counter() - start)
    return min(times[0]), min(times[1])


def json_reading(n: int, repeats: int) -> None:
    body = json_body(n)
    with collection_paused():  # as the service and bop convert read
        took, floor = best_of_both(lambda: json_read(body), lambda: typed_decode(body), 2 * repeats)
    line(f"{n} poses, a {len(body) / 1e6:.0f} MB JSON body read into arrays", took,
         "msgspec typed decode, same", floor, 1.2)


def over_http(url: str, object_id: str, n: int, repeats: int, local: float) -> None:
    """Client side, loopback: with the standard library's client (the leanest framing Python has)
    and with httpx (what pimech.client uses), each against the pipeline in process."""
    r, t = poses(n)
    arrow = poses_stream(r, t)
    records = json_body(n)
    path = f"/v1/objects/{object_id}/poses/canonicalize"
    host, port = url.removeprefix("http://").split(":")
    lean = http.client.HTTPConnection(host, int(port), timeout=300)
    answers: list[bytes] = []

    def stdlib(body: bytes, kind: str, decode: bool = True) -> None:
        lean.request("POST", path, body=body, headers={"Content-Type": kind})
        answer = lean.getresponse()
        data = answer.read()
        assert answer.status == 200, data[:300]
        answers[:] = [data]
        if not decode:
            return
        if kind == ARROW.media_type:
            pa.ipc.open_stream(data).read_all()
        else:
            json.loads(data)

    with httpx.Client(timeout=300) as client:
        def with_httpx(body: bytes) -> None:
            answer = client.post(url + path, content=body, headers={"Content-Type": ARROW.media_type})
            answer.raise_for_status()
            pa.ipc.open_stream(answer.content).read_all()

        stdlib(arrow, ARROW.media_type)  # the pose path's kernels warm
        as_arrow = best_of(lambda: stdlib(arrow, ARROW.media_type), repeats)
        as_httpx = best_of(lambda: with_httpx(arrow), repeats)
        stdlib(records, "application/json", decode=False)
        answer_doc = msgspec.json.decode(answers[0])
        with collection_paused():  # this process's: the floor's decode and write run here
            json_served, own = best_of_both(lambda: stdlib(records, "application/json", decode=False),
                                            lambda: (typed_decode(records), orjson.dumps(answer_doc)),
                                            max(1, repeats // 2))
    lean.close()
    echo = bare_echo(arrow, repeats)
    line(f"{n} poses as Arrow over HTTP (http.client)", as_arrow, "the pipeline in process", local, 1.5)
    line("  the same bytes echoed by a bare uvicorn app", echo, "the pipeline in process", local, None)
    line("  Arrow over HTTP, beyond echo + pipeline", as_arrow - echo - local, "the pipeline in process", local, None)
    line(f"{n} poses as Arrow over HTTP (httpx)", as_httpx, "the pipeline in process", local, 1.5)
    line(f"{n} poses as JSON over HTTP (answer not decoded)", json_served, "Arrow HTTP + decode + write",
         as_arrow + own, 1.2)


def bare_echo(body: bytes, repeats: int) -> float:
    """``body`` in and out through uvicorn's httptools protocol and nothing else (:mod:`benchmarks.echo`):
    what any service on this stack pays to move it, before routing, limits or work."""
    port = free_port()
    server = subprocess.Popen([sys.executable, "-m", "uvicorn", "benchmarks.echo:app", "--http", "httptools",
                               "--port", str(port), "--log-level", "warning"], cwd=ROOT)
    try:
        for _ in range(300):
            try:
                httpx.get(f"http://127.0.0.1:{port}/", timeout=1)
                break
            except httpx.HTTPError:
                time.sleep(0.1)
        lean = http.client.HTTPConnection("127.0.0.1", port, timeout=300)

        def echo() -> None:
            lean.request("POST", "/", body=body, headers={"Content-Type": "application/octet-stream"})
            answer = lean.getresponse()
            assert len(answer.read()) == len(body)

        echo()
        took = best_of(echo, repeats)
        lean.close()
        return took
    finally:
        server.terminate()
        server.wait()


def whole_process(args: list[str], repeats: int) -> float:
    def run() -> None:
        subprocess.run(args, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    run()
    return best_of(run, repeats)


def command_line(repeats: int, model: Path, cache: str) -> None:
    empty = whole_process([sys.executable, "-c", "pass"], repeats)
    pimech = [sys.executable, "-m", "pimech.cli"]
    for args in (["--help"], ["poses", "canonicalize", "--help"], ["bop", "convert", "--help"],
                 ["token", "new", "--help"], ["serve", "--help"]):
        took = whole_process([*pimech, *args], repeats)
        line(f"pimech {' '.join(args)} (whole process)", took, "python -c pass", empty, None, 0.3)
    with tempfile.TemporaryDirectory() as folder:
        pose = Path(folder) / "one.json"
        pose.write_text(json.dumps([{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500]}]))
        args = [*pimech, "poses", "canonicalize", str(model), "--input", str(pose), "--cache", cache,
                "--output", str(Path(folder) / "out.json")]
        took = whole_process(args, repeats)
    line("pimech poses canonicalize, cached report, 1 pose", took, "python -c pass", empty, None, 0.5)


def parse_one_at_a_time(files: list[Path]) -> None:
    """Each file read and parsed, then dropped, with the cyclic collector paused: as a conversion
    holds one scene at a time. Holding every parsed file at once, with the collector running,
    takes about twice as long (each collection walks the files parsed before), a floor too lenient."""
    with collection_paused():
        for f in files:
            msgspec.json.decode(f.read_bytes())


def parse_and_write(files: list[Path], folder: Path) -> None:
    """What any conversion that writes a verified output pays beside the parse: each file parsed,
    written back pretty-printed by orjson, both hashed (a resumable run's manifest) and written
    atomically and durably (a temporary file, fsync, rename), with nothing converted."""
    with collection_paused():
        for f in files:
            raw = f.read_bytes()
            out = orjson.dumps(msgspec.json.decode(raw), option=orjson.OPT_INDENT_2)
            hashlib.sha256(raw).hexdigest(), hashlib.sha256(out).hexdigest()
            tmp = folder / f".{f.parent.name}.tmp"
            with open(tmp, "wb") as fh:
                fh.write(out)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, folder / f"{f.parent.name}.json")


def bop_convert(records: int, scenes: int, folder: Path) -> None:
    """``bop convert`` with the models already in the cache, against msgspec's parse of the same files."""
    per_image = 10
    dataset = write_dataset(folder / "ds", splits={"train_pbr": scenes}, images=max(1, records // (scenes * per_image)),
                            per_image=per_image, unknown=None)
    files = sorted(dataset.glob("*/*/scene_gt.json"))
    parse = best_of(lambda: parse_one_at_a_time(files), 3)
    written = folder / "written"
    written.mkdir()
    rewrite = best_of(lambda: parse_and_write(files, written), 3)
    shutil.rmtree(written)
    cache = f"sqlite:///{folder}/bop.sqlite3"
    run_cli("bop", "convert", str(dataset), str(folder / "warm"), "--to", "canonical", "--jobs", "1", "--cache",
            cache, "--quiet")  # every model analysed once, into the cache
    for jobs in (1, 2):
        out = folder / f"out{jobs}"
        seconds, _ = run_cli("bop", "convert", str(dataset), str(out), "--to", "canonical", "--jobs", str(jobs),
                             "--cache", cache, "--quiet")
        shutil.rmtree(out)
        line(f"bop convert, {records} records in {scenes} scenes, {jobs} job{'s' if jobs > 1 else ''}", seconds,
             "msgspec parse of the files", parse, 2.0 if jobs == 1 else None)
    line("  parse, write back, hash, durable write (no conversion)", rewrite, "msgspec parse of the files", parse, None)


def busy_seconds() -> float:
    """The seconds this machine's cores have been busy since it started (every process's)."""
    with open("/proc/stat") as f:
        ticks = [int(x) for x in f.readline().split()[1:]]
    idle = ticks[3] + ticks[4]  # idle and waiting for I/O
    return (sum(ticks[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def collection(models: int, folder: Path, repeats: int) -> None:
    """``models-info`` on ``models`` models, start-up included: 2 workers against 1 (best of
    ``repeats``, at most 3: each run takes seconds)."""
    makers = [lambda: shapes.prism(6), lambda: shapes.cylinder(), lambda: shapes.cone(),
              lambda: shapes.asymmetric(), lambda: shapes.box(1, 2, 3), lambda: shapes.pyramid(5)]
    target = folder / "models"
    target.mkdir()
    for i in range(models):
        v, f = makers[i % len(makers)]()
        write_mesh(v * (20 + i), f, target / f"obj_{i + 1:06d}", "ply")
    def timed(*args: str) -> tuple[float, float]:
        """Wall and CPU seconds of one models-info run. The CPU time is the machine's (all of its
        cores' busy time, from /proc/stat), as the local workers are forked by a fork server
        that this process never waits for, so their time reaches no rusage of ours."""
        before = busy_seconds()
        wall, _ = run_cli("models-info", str(target), "--output", str(folder / "mi.json"), "--cache", "off", *args)
        return wall, busy_seconds() - before

    runs = max(1, min(3, repeats))
    one, cpu_one = min(timed("--jobs", "1") for _ in range(runs))
    two, cpu_two = min(timed("--jobs", "2") for _ in range(runs))
    # One worker is not one core: Open3D's queries run on a thread pool of their own. What bounds
    # W workers on C cores is the CPU time they take in all: they cannot finish before it is
    # spread over min(W, C) cores, except the imports, paid once by the fork server before any
    # worker starts, on one core.
    cores = min(2, os.cpu_count() or 1)
    empty = whole_process([sys.executable, "-c", "pass"], runs)
    imports = whole_process([sys.executable, "-c", f"import {ANALYSIS_PRELOAD[0]}"], runs) - empty
    bound = one / (imports + (cpu_two - imports) / cores)
    print(f"models-info, 1 local worker: {cpu_one:.1f} CPU-s in {one:.1f} s ({cpu_one / one:.2f} cores busy); "
          f"2 workers: {cpu_two:.1f} CPU-s, of which {imports:.1f} s of imports on one core, so on {cores} cores "
          f"at most {bound:.2f}x faster")
    address, procs = dask_cluster(2, preload=ANALYSIS_PRELOAD)
    try:
        cluster = min(run_cli("models-info", str(target), "--output", str(folder / "mi.json"), "--cache", "off",
                              "--scheduler", address)[0] for _ in range(runs))
    finally:
        for p in procs[::-1]:
            p.terminate()
            p.wait()
    # A speed-up is the floor over the time: printed as its inverse against the target's.
    line(f"models-info, {models} models, 2 local workers", two, "1 local worker", one, 1 / 1.6)
    line(f"models-info, {models} models, Dask (2 workers)", cluster, "1 local worker", one, 1 / 1.5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--records", type=int, default=300_000, help="bop convert: records in all")
    parser.add_argument("--scenes", type=int, default=30)
    parser.add_argument("--models", type=int, default=24, help="models-info: models")
    parser.add_argument("--calls-only", action="store_true", help="skip the dataset and collection lines")
    args = parser.parse_args()
    # This process's floors and pipeline run under the C heap policy of the processes they are
    # compared with (the CLI, the service): otherwise a floor's speed depends on what was freed
    # before it (the parse of the same files took 266 or 466 ms by the order of the lines).
    keep_heap()
    v, f = shapes.prism(6, 20.0, 30.0)
    with tempfile.TemporaryDirectory() as folder:
        model = Path(folder) / "prism.ply"
        model.write_bytes(ply_bytes(v, f))
        cache = f"sqlite:///{folder}/cache.sqlite3"
        report = analyze(model, cache=cache)
        print(f"model: a hexagonal prism (D6); best of {args.repeats}; columns: measured, floor, ratio")
        local = pipeline(report, args.poses, args.repeats)
        json_reading(args.poses, args.repeats)
        port = free_port()
        server = start_server(port, cache)
        try:
            url = f"http://127.0.0.1:{port}"
            created = httpx.post(url + "/v1/objects", content=model.read_bytes(), timeout=120,
                                 headers={"Content-Type": "model/ply"}).json()
            over_http(url, created["object_id"], args.poses, args.repeats, local)
        finally:
            server.terminate()
            server.wait()
        command_line(args.repeats, model, cache)
        if not args.calls_only:
            bop_convert(args.records, args.scenes, Path(folder))
            collection(args.models, Path(folder), args.repeats)


if __name__ == "__main__":
    main()
