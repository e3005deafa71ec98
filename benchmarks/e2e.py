"""What a user pays per call, each next to its floor measured in the same run (issue #24):

* the pose pipeline in process (Arrow bytes in, canonicalise, Arrow bytes out) against one
  batched numpy matmul of the same rotations;
* the same over HTTP (client side, loopback) against the pipeline in process, and JSON over
  HTTP against Arrow over HTTP;
* the command line's start (``pimech --help``, a subcommand's ``--help``, ``pimech poses`` on a
  cached report with one pose) against an empty interpreter, by a whole-process timer.

    python -m benchmarks.e2e [--poses 100000] [--repeats 5]

Each line prints the measured seconds, the floor, their ratio and the target of the issue.
(Run as a module from the repository root.)
"""

from __future__ import annotations

import argparse
import http.client
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import httpx
import numpy as np
import pyarrow as pa
from scipy.spatial.transform import Rotation

from benchmarks.canonicalize import best_of
from benchmarks.service import start_server
from pimech import poseio
from pimech.analysis import analyze
from pimech.client import poses_stream
from pimech.report import Report
from tests.support import shapes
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
        verdict = f"  target <= {target:g}x: " + ("met" if ratio <= target else "NOT met")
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
    in_process(report, body)  # compiled kernels loaded and warm
    took = best_of(lambda: in_process(report, body), repeats)
    line(f"{n} poses Arrow -> canonicalize -> Arrow, in process", took, "one batch matmul", floor, 2.0)
    return took


def over_http(url: str, object_id: str, n: int, repeats: int, local: float) -> None:
    """Client side, loopback: with the standard library's client (the leanest framing Python has)
    and with httpx (what pimech.client uses), each against the pipeline in process."""
    r, t = poses(n)
    arrow = poses_stream(r, t)
    records = json.dumps({"poses": [{"cam_R_m2c": a.tolist(), "cam_t_m2c": b.tolist()}
                                    for a, b in zip(r.reshape(-1, 9), t, strict=True)]}).encode()
    path = f"/v1/objects/{object_id}/poses/canonicalize"
    host, port = url.removeprefix("http://").split(":")
    lean = http.client.HTTPConnection(host, int(port), timeout=300)

    def stdlib(body: bytes, kind: str) -> None:
        lean.request("POST", path, body=body, headers={"Content-Type": kind})
        answer = lean.getresponse()
        data = answer.read()
        assert answer.status == 200, data[:300]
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
        as_json = best_of(lambda: stdlib(records, "application/json"), max(1, repeats // 2))
    lean.close()
    line(f"{n} poses as Arrow over HTTP (http.client)", as_arrow, "the pipeline in process", local, 1.5)
    line(f"{n} poses as Arrow over HTTP (httpx)", as_httpx, "the pipeline in process", local, 1.5)
    line(f"{n} poses as JSON over HTTP (http.client)", as_json, "Arrow over HTTP", as_arrow, 3.0)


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    v, f = shapes.prism(6, 20.0, 30.0)
    with tempfile.TemporaryDirectory() as folder:
        model = Path(folder) / "prism.ply"
        model.write_bytes(ply_bytes(v, f))
        cache = f"sqlite:///{folder}/cache.sqlite3"
        report = analyze(model, cache=cache)
        print(f"model: a hexagonal prism (D6); best of {args.repeats}; columns: measured, floor, ratio")
        local = pipeline(report, args.poses, args.repeats)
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


if __name__ == "__main__":
    main()
