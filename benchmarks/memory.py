"""Memory: the memory model of an analysis, hostile files at the CLI, bombs and load at the service.

    python -m benchmarks.memory            # all three parts
    python -m benchmarks.memory --part model|files|service [--load-seconds 20]

*model*: peak RSS of ``pimech analyze`` (a fresh process each) on meshes of 10⁴–10⁶ triangles, clouds
of 10⁵–10⁶ points, a box with a 4096² texture and the largest binary PLY the default upload limit
(256 MB) admits; the fit ``peak ≈ base + b × triangles`` (and per point, per texel) printed beside
each measure. *files*: every known bomb and every kept fuzz input of at most 1 MiB through ``pimech
analyze``: exit status, seconds and peak RSS against the target (exit 0 or 2 with one line, ≤ 30 s,
≤ 1 GiB). *service*: four glTF bombs at once beside a normal upload at ``pimech serve --workers 2``
(each answer and its time, the process tree's peak), then hostile uploads beside normal traffic for
``--load-seconds``: requests a second of each, 5xx answers, the peak.

(Run as a module from the repository root: it reuses the test suite's shapes and servers.)
"""

from __future__ import annotations

import argparse
import concurrent.futures
import io
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
from PIL import Image

from tests.support import coloured, fuzz, shapes
from tests.support.bombs import BOMBS
from tests.support.servers import Server, rss

#: Runs a command and prints its peak RSS in kB (RUSAGE_CHILDREN of a fresh parent: this case's own).
_PEAK = ("import resource, subprocess, sys\n"
         "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
         "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
         "sys.stdout.write(p.stderr)\n")
UPLOAD_LIMIT = 256 * 2**20


def measure(path: Path, *flags: str) -> tuple[int, float, float, str]:
    """``(exit status, seconds, peak RSS in MB, stderr)`` of ``pimech analyze path``."""
    started = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _PEAK, sys.executable, "-m", "pimech.cli", "analyze", str(path),
                          "--cache", "off", *flags], capture_output=True, text=True)
    seconds = time.perf_counter() - started
    head, _, stderr = out.stdout.partition("\n")
    code, peak_kb = (int(x) for x in head.split())
    return code, seconds, peak_kb / 1024, stderr


def _textured_box(directory: Path, side: int) -> Path:
    """A box (one red face) as OBJ + MTL + a ``side``² JPEG texture of noise."""
    path = coloured.box_one_face().obj_files(directory)
    pixels = np.random.default_rng(0).integers(0, 255, (side, side, 3), dtype=np.uint8)
    out = io.BytesIO()
    Image.fromarray(pixels).save(out, format="JPEG", quality=90)
    (directory / "texture.png").unlink()
    (directory / "texture.jpg").write_bytes(out.getvalue())
    (directory / "model.mtl").write_text("newmtl paint\nKd 1 1 1\nmap_Kd texture.jpg\n")
    return path


def part_model(tmp: Path) -> None:
    print("memory model: peak RSS of `pimech analyze`, a fresh process each")
    rows = []
    for faces in (10_000, 100_000, 1_000_000):
        path = tmp / f"torus{faces}.ply"
        path.write_bytes(shapes.binary_ply(*shapes.bumpy_torus(faces)))
        rows.append(("mesh", faces, path))
    for points in (100_000, 1_000_000):
        path = tmp / f"cloud{points}.npy"
        np.save(path, np.random.default_rng(0).normal(size=(points, 3)) * [1, 2, 3])
        rows.append(("cloud", points, path))
    largest = UPLOAD_LIMIT // 19  # 12 bytes a vertex, 13 a triangle, two triangles a vertex
    path = tmp / "largest.ply"
    path.write_bytes(shapes.binary_ply(*shapes.bumpy_torus(largest)))
    rows.append(("mesh (largest upload)", largest, path))
    measured: dict[tuple[str, int], float] = {}
    for kind, size, path in rows:
        code, seconds, peak, _ = measure(path)
        measured[(kind.split()[0], size)] = peak
        print(f"  {kind:<24}{size:>10} {path.stat().st_size / 2**20:8.1f} MB file  exit {code}  {seconds:6.1f} s"
              f"  peak {peak:7.0f} MB")
    meshes = sorted((s, p) for (k, s), p in measured.items() if k == "mesh")
    sizes, peaks = np.array([s for s, _ in meshes], float), np.array([p for _, p in meshes])
    per_face, base = np.polyfit(sizes, peaks, 1)
    clouds = sorted((s, p) for (k, s), p in measured.items() if k == "cloud")
    per_point = (clouds[-1][1] - clouds[0][1]) / (clouds[-1][0] - clouds[0][0])
    texture = tmp / "textured"
    texture.mkdir()
    code, seconds, peak, _ = measure(_textured_box(texture, 4096))
    small = tmp / "small"
    small.mkdir()
    _, _, plain, _ = measure(_textured_box(small, 64))
    per_texel = (peak - plain) / 4096**2
    print(f"  {'box, 4096² texture':<24}{4096**2:>10} texels  exit {code}  {seconds:6.1f} s  peak {peak:7.0f} MB")
    print(f"  fit: peak ≈ {base:.0f} MB + {per_face * 2**20:.0f} B × triangles (+ {per_point * 2**20:.0f} B a cloud "
          f"point, {per_texel * 2**20:.1f} B a texel)")
    for s, p in meshes:
        print(f"    {s:>10} triangles: measured {p:7.0f} MB, fit {base + per_face * s:7.0f} MB")


def part_files(tmp: Path) -> None:
    print("hostile files ≤ 1 MiB at `pimech analyze`: target exit 0, or 2 with one line; ≤ 30 s; ≤ 1 GiB peak")
    inputs = [(name, fmt, data) for name, (fmt, data) in BOMBS.items()]
    inputs += [(f"{p.parent.name}/{p.name}", _suffix(p.parent.name), p.read_bytes()) for p in fuzz.CORPUS.glob("*/*")
               if _suffix(p.parent.name)]
    worst_s = worst_mb = 0.0
    failed = []
    for name, fmt, data in inputs:
        if len(data) > 2**20:
            continue
        path = tmp / f"input.{fmt}"
        path.write_bytes(data)
        code, seconds, peak, stderr = measure(path)
        worst_s, worst_mb = max(worst_s, seconds), max(worst_mb, peak)
        one_line = code == 0 or (code == 2 and stderr.count("\n") == 1)
        if not one_line or seconds > 30 or peak > 1024:
            failed.append(f"{name}: exit {code}, {seconds:.1f} s, {peak:.0f} MB: {stderr.strip()[:120]}")
    print(f"  {len(inputs)} inputs: slowest {worst_s:.1f} s, largest peak {worst_mb:.0f} MB; "
          f"{'target met' if not failed else 'NOT met'}")
    for line in failed:
        print("   ", line)


def _suffix(target: str) -> str | None:
    return target if target in ("ply", "obj", "off", "stl", "glb", "gltf", "npy", "pcd", "xyz") else None


class _Peak(threading.Thread):
    """The largest RSS of a process tree, sampled every 20 ms."""

    def __init__(self, pid: int) -> None:
        super().__init__(daemon=True)
        self.pid, self.peak, self.running = pid, 0, True

    def run(self) -> None:
        while self.running:
            self.peak = max(self.peak, rss(self.pid))
            time.sleep(0.02)


def _upload(url: str, data: bytes, fmt: str) -> tuple[int, float]:
    started = time.perf_counter()
    status = httpx.post(url + "/v1/objects", content=data, params={"format": fmt}, timeout=120,
                        headers={"content-type": "application/octet-stream"}).status_code
    return status, time.perf_counter() - started


def part_service(tmp: Path, load_seconds: float) -> None:
    srv = Server(f"sqlite:///{tmp / 'cache.sqlite3'}", workers=2).start()
    assert srv.proc is not None
    peak = _Peak(srv.proc.pid)
    peak.start()
    try:
        print("service (pimech serve --workers 2): four glTF bombs at once beside a normal upload")
        bombs = ["bufferless.glb", "bufferless_1e12.glb", "sparse_base.glb", "instances.glb"]
        with concurrent.futures.ThreadPoolExecutor(5) as pool:
            answers = [pool.submit(_upload, srv.url, BOMBS[b][1], "glb") for b in bombs]
            normal = pool.submit(_upload, srv.url, shapes.binary_ply(*shapes.cube(1.5)), "ply")
            for name, answer in zip(bombs, answers, strict=True):
                status, seconds = answer.result()
                print(f"  {name:<22}{status:>5} {seconds:7.2f} s   target 413/422 within 5 s: "
                      f"{'met' if status in (413, 422) and seconds <= 5 else 'NOT met'}")
            status, seconds = normal.result()
            print(f"  {'normal upload':<22}{status:>5} {seconds:7.2f} s")
        print(f"  process tree peak {peak.peak / 2**20:.0f} MB   target <= 2048 MB: "
              f"{'met' if peak.peak <= 2 * 2**30 else 'NOT met'}")
        _load(srv, load_seconds, peak)
    finally:
        peak.running = False
        srv.stop()


def _load(srv: Server, seconds: float, peak: _Peak) -> None:
    counts = {"hostile": 0, "normal": 0}
    errors = {"hostile": 0, "normal": 0}
    deadline = time.monotonic() + seconds
    hostile = [BOMBS[b][1] for b in ("bufferless.glb", "sparse_base.glb", "instances.glb")]

    def send(kind: str, k: int) -> None:
        rng = np.random.default_rng(k)
        while time.monotonic() < deadline:
            if kind == "hostile":
                status, _ = _upload(srv.url, hostile[counts[kind] % len(hostile)], "glb")
            else:  # a new box each time: a real analysis, not a cached answer
                status, _ = _upload(srv.url, shapes.binary_ply(*shapes.box(*(1 + rng.random(3)))), "ply")
            counts[kind] += 1
            errors[kind] += status >= 500

    threads = [threading.Thread(target=send, args=(k, i)) for i, k in enumerate(["hostile"] * 4 + ["normal"] * 2)]
    peak.peak = 0
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print(f"load for {seconds:g} s: {counts['hostile'] / seconds:.1f} hostile uploads/s (4 clients) beside "
          f"{counts['normal'] / seconds:.1f} normal analyses/s (2 clients); 5xx: {errors['hostile']} hostile, "
          f"{errors['normal']} normal; process tree peak {peak.peak / 2**20:.0f} MB")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=["model", "files", "service"], action="append")
    parser.add_argument("--load-seconds", type=float, default=20.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for part in args.part or ["files", "service", "model"]:
            folder = Path(tmp) / part
            folder.mkdir()
            if part == "model":
                part_model(folder)
            elif part == "files":
                part_files(folder)
            else:
                part_service(folder, args.load_seconds)


if __name__ == "__main__":
    main()
