"""Whole-dataset figures on this machine:

* a generated BOP dataset of 10⁶ pose records over 100 scenes (4 models)
  converted to canonical labels: records/s of the conversion itself (arrays in,
  arrays out, one core), of conversion with the records' materialisation, and
  the wall time of ``pimech bop convert`` end to end (JSON parsed and written
  with orjson) with 1 and 2 local processes, with the peak memory;
* ``models-info`` throughput (models/s) on 1 and 2 local workers and on a
  local Dask cluster of 2 workers (the scaling ratio);
* 100k poses canonicalised over HTTP as Arrow, beside JSON and NPY.

    python -m benchmarks.datasets [--records 1000000] [--scenes 100] [--models 16]

(Run as a module from the repository root: it reuses the test suite's dataset
and shape generators.)
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import orjson

from tests.support.servers import free_port

ROOT = Path(__file__).resolve().parent.parent


def run_cli(*args: str) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of one ``pimech`` run (children included)."""
    start = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    subprocess.run([sys.executable, "-m", "pimech.cli", *args], check=True, stdout=subprocess.DEVNULL)
    peak = max(before, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024
    return time.perf_counter() - start, peak


def conversion_core(dataset: Path) -> tuple[int, float, float, float]:
    """Records, and seconds for: JSON parse, materialisation (lists to arrays), conversion."""
    import pimech
    from pimech.labels import convert
    from pimech.poseio.records import pose_arrays

    reports = {int(p.stem.split("_")[1]): pimech.analyze(p) for p in sorted((dataset / "models").glob("obj_*.ply"))}
    parse = materialise = conv = 0.0
    count = 0
    for path in sorted(dataset.glob("*/*/scene_gt.json")):
        t0 = time.perf_counter()
        doc = orjson.loads(path.read_bytes())
        t1 = time.perf_counter()
        by_obj: dict[int, list] = {}
        for recs in doc.values():
            for rec in recs:
                by_obj.setdefault(rec["obj_id"], []).append(rec)
        arrays = {obj: pose_arrays(recs, check_booleans=False) for obj, recs in by_obj.items() if obj in reports}
        t2 = time.perf_counter()
        for obj, (rot, tra) in arrays.items():
            convert(reports[obj], "canonicalize", rot, tra, frame="model")
            count += len(rot)
        t3 = time.perf_counter()
        parse, materialise, conv = parse + t1 - t0, materialise + t2 - t1, conv + t3 - t2
    return count, parse, materialise, conv


def dask_cluster(workers: int, preload: tuple[str, ...] = ()) -> tuple[str, list[subprocess.Popen[bytes]]]:
    """A scheduler and ``workers`` one-thread workers on this machine, each worker importing
    ``preload`` as it starts (``dask worker --preload``)."""
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).parent / "dask")
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    preloads = [arg for module in preload for arg in ("--preload", module)]
    procs += [subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--no-dashboard", *preloads],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(workers)]
    deadline = time.time() + 120
    while time.time() < deadline:
        try:
            with Client(address, timeout=5) as client:
                if len(client.scheduler_info()["workers"]) == workers:
                    return address, procs
        except OSError:
            pass
        time.sleep(0.5)
    raise RuntimeError("the Dask cluster did not start")


def conversion_figures(tmp: Path, records: int, scenes: int) -> None:
    """The conversion core's rates, and ``pimech bop convert`` end to end, on a written dataset."""
    from tests.support.bop_dataset import write_dataset

    per_image = 10
    images = max(1, records // (scenes * per_image))
    dataset = write_dataset(tmp / "ds", splits={"train_pbr": scenes}, images=images, per_image=per_image,
                            unknown=None)
    total = scenes * images * per_image
    count, parse, materialise, conv = conversion_core(dataset)
    print(f"{total} records in {scenes} scenes, 4 models")
    print(f"  conversion alone (arrays in, arrays out, one core): {count / conv / 1e6:.2f} M records/s")
    both = count / (conv + materialise) / 1e6
    print(f"  with materialisation (records to arrays):           {both:.2f} M records/s")
    print(f"  JSON parsing alone (orjson):                        {parse:.2f} s")
    for jobs in (1, 2):
        out = tmp / f"out{jobs}"
        seconds, peak = run_cli("bop", "convert", str(dataset), str(out), "--to", "canonical", "--jobs", str(jobs),
                                "--cache", "off", "--quiet")
        print(f"  pimech bop convert --jobs {jobs}: {seconds:.1f} s wall ({total / seconds / 1e3:.0f}k records/s "
              f"end to end), peak RSS {peak:.0f} MB")
        shutil.rmtree(out)
    big = write_dataset(tmp / "big", splits={"test": 1}, images=records // per_image, per_image=per_image,
                        unknown=None)
    seconds, peak = run_cli("bop", "convert", str(big), str(tmp / "bigout"), "--to", "canonical", "--jobs", "1",
                            "--cache", "off", "--quiet")
    size = (big / "test" / "000000" / "scene_gt.json").stat().st_size / 1e6
    print(f"  one scene of {records} records ({size:.0f} MB): {seconds:.1f} s, peak RSS {peak:.0f} MB "
          "(bounded by one scene)")


def models_info_figures(tmp: Path, count: int) -> None:
    """models-info throughput on local workers and on Dask: the zoo's models, scaled so that each is
    its own object."""
    import trimesh

    from tests.support import shapes
    from tests.support.formats import write_mesh

    models = tmp / "models"
    models.mkdir()
    makers = [lambda: shapes.prism(6), lambda: shapes.cylinder(), lambda: shapes.cone(),
              lambda: shapes.asymmetric(), lambda: shapes.box(1, 2, 3), lambda: shapes.pyramid(5)]
    for i in range(count):
        v, f = makers[i % len(makers)]()
        while len(f) < 20_000:  # the same surface, finer: about a second of analysis each
            v, f = trimesh.remesh.subdivide(v, f)
        write_mesh(v * (20 + i), f, models / f"obj_{i + 1:06d}", "ply")
    timings = {}
    for label, extra in (("1 local worker", ["--jobs", "1"]), ("2 local workers", ["--jobs", "2"])):
        timings[label], _ = run_cli("models-info", str(models), "--output", str(tmp / "mi.json"), "--cache", "off",
                                    *extra)
    address, procs = dask_cluster(2)
    try:
        timings["Dask, 2 workers"], _ = run_cli("models-info", str(models), "--output", str(tmp / "mi.json"),
                                                "--cache", "off", "--scheduler", address)
    finally:
        for p in procs[::-1]:
            p.terminate()
            p.wait()
    print(f"models-info on {count} models (wall, start-up included):")
    for label, seconds in timings.items():
        print(f"  {label:<16} {seconds:6.1f} s  {count / seconds:5.2f} models/s  "
              f"({timings['1 local worker'] / seconds:.2f}x one worker)")


def http_figures(tmp: Path) -> None:
    """100k poses canonicalised over HTTP in each body format, on a real uvicorn."""
    import httpx
    import trimesh

    from benchmarks.service import pose_batches, start_server
    from tests.support import shapes

    port = free_port()
    proc = start_server(port, f"sqlite:///{tmp}/svc.sqlite3")
    try:
        v, f = shapes.prism(6)
        data = trimesh.Trimesh(v * 30, f, process=False).export(file_type="ply")
        base = f"http://127.0.0.1:{port}"
        oid = httpx.post(base + "/v1/objects", content=data, headers={"content-type": "model/ply"},
                         timeout=120).json()["object_id"]
        js, npy, arrow = pose_batches(f"{base}/v1/objects/{oid}/poses/canonicalize", 100_000)
        print(f"100000 poses canonicalised over HTTP: Arrow {arrow:.3f} s, NPY {npy:.3f} s, JSON {js:.3f} s")
    finally:
        proc.terminate()
        proc.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=1_000_000)
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument("--models", type=int, default=16, help="models for the models-info figures")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp())
    try:
        conversion_figures(tmp, args.records, args.scenes)
        models_info_figures(tmp, args.models)
        http_figures(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
