"""The BOP toolkit itself (``../shared/reference/bop_toolkit``, MIT, a fixed commit): the oracle the
scoring tests compare with, imported as it is published, never copied."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2].parent / "shared" / "reference" / "bop_toolkit"
if not (ROOT / "bop_toolkit_lib").is_dir():
    raise ImportError(f"the BOP toolkit is not at {ROOT}: the scoring tests compare with it")
sys.path.insert(0, str(ROOT))

from bop_toolkit_lib import misc, pose_error, pose_matching, score  # noqa: E402

__all__ = ["ROOT", "misc", "pose_error", "pose_matching", "run_script", "score"]


def run_script(script: str, datasets: Path, results: Path, evaluation: Path, *args: str) -> None:
    """Run one of the toolkit's ``scripts/`` as it is published: its paths from the environment
    (``BOP_PATH`` and the rest), its own ``python`` subprocesses this interpreter."""
    env = {**os.environ, "BOP_PATH": str(datasets), "BOP_RESULTS_PATH": str(results),
           "BOP_EVAL_PATH": str(evaluation), "PYTHONPATH": str(ROOT), "BOP_NUM_WORKERS": "1",
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / script), f"--results_path={results}",
                           f"--eval_path={evaluation}", "--num_workers=1", *args],
                          env=env, capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        raise AssertionError(f"{script} failed ({done.returncode}):\n{done.stderr[-3000:]}")
