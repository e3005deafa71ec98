"""The BOP toolkit itself (``../shared/reference/bop_toolkit``, MIT, a fixed commit): the oracle the
scoring tests compare with, imported as it is published, never copied."""

from __future__ import annotations

import json
import os
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2].parent / "shared" / "reference" / "bop_toolkit"
if not (ROOT / "bop_toolkit_lib").is_dir():  # a checkout without CI's shared folder beside it
    pytest.skip(f"the BOP toolkit, which the scoring tests compare with, is not at {ROOT}",
                allow_module_level=True)
sys.path.insert(0, str(ROOT))

from bop_toolkit_lib import config, dataset_params, misc, pose_error, pose_matching, score  # noqa: E402

__all__ = ["BOP19", "ROOT", "bop19_recalls", "bop24_scores", "dataset_params", "misc", "pose_error", "pose_matching",
           "run_script", "run_script_here", "score"]


def run_script(script: str, datasets: Path, results: Path, evaluation: Path, *args: str) -> None:
    """Run one of the toolkit's ``scripts/`` as it is published: its paths from the environment
    (``BOP_PATH`` and the rest), its own ``python`` subprocesses this interpreter, one worker."""
    env = {**os.environ, "BOP_PATH": str(datasets), "BOP_RESULTS_PATH": str(results),
           "BOP_EVAL_PATH": str(evaluation), "PYTHONPATH": str(ROOT), "BOP_NUM_WORKERS": "1",
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / script), *args],
                          env=env, capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        raise AssertionError(f"{script} failed ({done.returncode}):\n{done.stderr[-3000:]}")


def run_script_here(script: str, datasets: Path, results: Path, evaluation: Path, *args: str) -> None:
    """:func:`run_script` in this interpreter: the published script's own code (``runpy``), its
    paths set where it reads them (``bop_toolkit_lib.config``, which reads the environment once).
    For a script run many times over, as ``eval_bop19_pose.py`` runs ``eval_calc_scores.py`` once
    per threshold: each fresh interpreter and the toolkit's imports cost 0.7 s of CPU."""
    paths = {"datasets_path": str(datasets), "results_path": str(results), "eval_path": str(evaluation)}
    saved = {name: getattr(config, name) for name in paths}, sys.argv
    for name, value in paths.items():
        setattr(config, name, value)
    sys.argv = [str(ROOT / "scripts" / script), *args]
    try:
        runpy.run_path(sys.argv[0], run_name="__main__")
    except SystemExit as done:
        if done.code not in (None, 0):
            raise AssertionError(f"{script} failed ({done.code})") from done
    finally:
        for name, value in saved[0].items():
            setattr(config, name, value)
        sys.argv = saved[1]


def bop24_scores(datasets: Path, results: Path, evaluation: Path, name: str) -> dict[str, float]:
    """``eval_bop24_pose.py`` on the results file ``results/name``: its ``scores_bop24.json``."""
    run_script("eval_bop24_pose.py", datasets, results, evaluation, f"--results_path={results}",
               f"--eval_path={evaluation}", "--num_workers=1", f"--result_filenames={name}")
    return json.loads((evaluation / name.split(".")[0] / "scores_bop24.json").read_text())


#: eval_bop19_pose.py's settings of MSSD and MSPD (its ``p``): every target's inst_count best
#: estimates, the inst_count most visible ground truths valid, its thresholds and its step.
BOP19 = {"n_top": -1, "visib_gt_min": -1, "max_sym_disc_step": 0.01,
         "thresholds": {"mssd": list(np.arange(0.05, 0.51, 0.05)), "mspd": list(np.arange(5, 51, 5))}}


def bop19_recalls(datasets: Path, results: Path, evaluation: Path, name: str, error: str) -> list[float]:
    """The recall of ``error`` (MSSD or MSPD) at each of BOP19's thresholds, as
    ``eval_bop19_pose.py`` makes it: its ``eval_calc_errors.py`` and ``eval_calc_scores.py`` run
    as published with the arguments it gives them (the script itself also computes VSD, whose
    renderers cannot be installed here)."""
    common = [f"--eval_path={evaluation}", "--targets_filename=test_targets_bop19.json"]
    run_script("eval_calc_errors.py", datasets, results, evaluation, f"--n_top={BOP19['n_top']}",
               f"--error_type={error}", f"--result_filenames={name}", f"--results_path={results}", *common,
               f"--max_sym_disc_step={BOP19['max_sym_disc_step']}", "--skip_missing=1", "--num_workers=1")
    error_dir = Path(name.split(".")[0]) / misc.get_error_signature(error, BOP19["n_top"])
    recalls = []
    for th in BOP19["thresholds"][error]:
        run_script_here("eval_calc_scores.py", datasets, results, evaluation, f"--error_dir_paths={error_dir}",
                        *common, f"--visib_gt_min={BOP19['visib_gt_min']}", f"--correct_th_{error}={th}")
        signature = misc.get_score_signature([th], BOP19["visib_gt_min"])
        recalls.append(json.loads((evaluation / error_dir / f"scores_{signature}.json").read_text())["recall"])
    return recalls
