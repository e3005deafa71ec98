"""Time to the first served request of ``scripts/run.sh`` on a fresh clone.

    python -m benchmarks.first_request [--open3d open3d|open3d-cpu] [--keep-pip-cache]

Clones the repository's HEAD into a temporary folder and runs ``bash scripts/run.sh`` there, as a
user does on a fresh machine: the set-up (system packages where missing, a new venv, every extra
installed from the package index; pip's cache off unless ``--keep-pip-cache``, so that wheels are
downloaded), then ``pimech serve``. Prints the seconds until ``/readyz`` answers 200, and until the
first model uploaded (``examples/obj_000001.ply``) is analysed and answered 201.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
PORT = 18777


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--open3d", default="open3d", choices=["open3d", "open3d-cpu"])
    parser.add_argument("--keep-pip-cache", action="store_true")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp())
    clone = folder / "pimech"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    env = {**os.environ, "PIMECH_PORT": str(PORT), "PIMECH_OPEN3D": args.open3d,
           "PIMECH_CACHE": f"sqlite:///{folder / 'cache.sqlite3'}"}
    env.pop("VIRTUAL_ENV", None)
    if not args.keep_pip_cache:
        env["PIP_NO_CACHE_DIR"] = "1"
    start = time.perf_counter()
    log = (folder / "run.log").open("w")
    proc = subprocess.Popen(["bash", "scripts/run.sh"], cwd=clone, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    try:
        ready = None
        while ready is None and proc.poll() is None:
            try:
                if httpx.get(f"http://127.0.0.1:{PORT}/readyz", timeout=2).status_code == 200:
                    ready = time.perf_counter() - start
            except httpx.HTTPError:
                time.sleep(0.5)
        if ready is None:
            raise SystemExit(f"run.sh exited with {proc.returncode}: see {folder / 'run.log'}")
        model = (clone / "examples" / "obj_000001.ply").read_bytes()
        answer = httpx.post(f"http://127.0.0.1:{PORT}/v1/objects", content=model,
                            headers={"content-type": "model/ply"}, timeout=300)
        served = time.perf_counter() - start
        print(f"scripts/run.sh on a fresh clone ({args.open3d}, pip cache "
              f"{'kept' if args.keep_pip_cache else 'off'}): ready in {ready:.0f} s, the first upload answered "
              f"{answer.status_code} at {served:.0f} s ({served - ready:.1f} s after ready)")
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=60)
        log.close()
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
