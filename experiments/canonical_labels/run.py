"""Run the experiment: one task per object, on one process per core.

Each object is independent: its data, its schemes, its four networks and its
scores are made in one worker process whose XLA, BLAS and numba run on one
thread each. The numbers therefore do not depend on how many workers there
are, and two workers keep a 2-core machine busy (per step, one thread is as
fast as two on matrices this small).
"""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from .data import GROUP_TYPES, analytic_object, dataset, folder_object, model_paths
from .evaluate import ObjectScores, markdown, plot, results_json, score
from .schemes import SCHEMES, build_schemes, label_ambiguity, paper_recipe


@dataclass(frozen=True)
class Config:
    """Sizes and budget (the same for every object and scheme)."""

    n_train: int
    n_test: int
    n_points: int
    steps: int
    batch: int = 32
    learning_rate: float = 2e-3
    warmup: int = 300
    partial: bool = False


#: The committed run: 4096 training and 1024 test poses per object, 128 points.
FULL = Config(n_train=4096, n_test=1024, n_points=128, steps=5000)
#: A smoke-sized run (minutes on a laptop); the trends, not the figures.
QUICK = Config(n_train=2048, n_test=256, n_points=64, steps=800, warmup=100)


@dataclass(frozen=True)
class Task:
    """One object: an analytic group type or a model file under a folder."""

    group: str | None = None
    path: str | None = None
    folder: str | None = None

    @property
    def label(self) -> str:
        return self.group or str(self.path)


#: Environment for the workers: one thread everywhere, CPU only, quiet. glibc's
#: malloc would hand the step's few-MB buffers back to the kernel after every
#: step (mmap/munmap and page faults: a quarter of the run in system time);
#: these thresholds keep them in the heap.
WORKER_ENV = {
    "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false",
    "JAX_PLATFORMS": "cpu",
    "MALLOC_MMAP_THRESHOLD_": str(2**32),
    "MALLOC_TRIM_THRESHOLD_": str(2**32),
    "MALLOC_TOP_PAD_": str(2**28),
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
    "NUMBA_THREADING_LAYER_PRIORITY": "omp workqueue tbb",  # no probe of an old TBB (a warning per worker)
    "TF_CPP_MIN_LOG_LEVEL": "2",
}

_TRAINERS: dict[Any, Any] = {}


def _pin(counter: Any) -> None:
    """Worker initialiser: one core per worker (XLA sizes its thread pool from the affinity)."""
    with counter.get_lock():
        k = counter.value
        counter.value += 1
    if hasattr(os, "sched_setaffinity"):
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[k % len(cpus)]})


def run_object(task: Task, config: Config, seed: int) -> ObjectScores:
    """Make, train and score one object (in a worker process)."""
    from .train import Budget, Trainer

    start = time.perf_counter()
    if task.group is not None:
        obj = analytic_object(task.group, seed)
    else:
        assert task.path is not None and task.folder is not None
        obj = folder_object(Path(task.path), Path(task.folder))
    schemes = build_schemes(obj)
    train, test = dataset(obj, config.n_train, config.n_test, config.n_points, seed, config.partial)
    budget = Budget(config.steps, config.batch, config.learning_rate, config.warmup)
    trainer = _TRAINERS.get(budget)
    if trainer is None:
        trainer = _TRAINERS[budget] = Trainer(budget)
    names = list(SCHEMES)
    targets = np.stack([schemes[n].targets(train.rotations) for n in names])
    params, curve = trainer.train(train.points, targets, [schemes[n].loss_group for n in names], seed)
    predictions = trainer.predict(params, test.points)
    out = ObjectScores(obj.name, obj.group, obj.truth, obj.diameter, seed)
    for k, n in enumerate(names):
        out.errors[n], out.mssd[n] = score(obj, schemes[n].to_model(predictions[k]), test.rotations)
        out.final_loss[n] = round(float(curve[-max(1, len(curve) // 20):, k].mean()), 4)
    out.detected = {n: schemes[n].detected or "—" for n in names}
    rng = np.random.default_rng(seed)
    for scheme in [schemes["raw"], schemes["canonical"], schemes["paper"], paper_recipe(obj, side="right")]:
        out.ambiguity_deg[scheme.name] = round(label_ambiguity(scheme, obj.symmetries, rng), 3)
    out.seconds = time.perf_counter() - start
    return out


def tasks_for(groups: tuple[str, ...], models: Path | None) -> list[Task]:
    tasks = [Task(group=g) for g in groups]
    if models is not None:
        tasks += [Task(path=str(p), folder=str(models)) for p in model_paths(models)]
    return tasks


def run(tasks: list[Task], config: Config, seeds: list[int], jobs: int, out: Path, command: str
        ) -> dict[str, Any]:
    """Run every task under every seed; write ``results.json``, ``results.md``, ``cdf.png``
    and ``command.txt`` to ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(WORKER_ENV)  # spawned workers inherit it before they import anything
    try:
        context = get_context("spawn")
        with ProcessPoolExecutor(max_workers=max(1, min(jobs, len(tasks))), mp_context=context,
                                 initializer=_pin, initargs=(context.Value("i", 0),)) as pool:
            runs = [(t, seed) for seed in seeds for t in tasks]
            futures = [pool.submit(run_object, t, config, seed) for t, seed in runs]
            objects = []
            for (t, seed), f in zip(runs, futures, strict=True):
                o = f.result()
                objects.append(o)
                medians = ", ".join(f"{n} {np.median(o.errors[n]):.1f}°" for n in SCHEMES)
                print(f"{t.label} (seed {seed}): {o.seconds:.0f} s; median {medians}", file=sys.stderr, flush=True)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    config_dict = asdict(config) | {"jobs": jobs, "objects": len(tasks)}
    results = results_json(objects, command, seeds, config_dict)
    results["wall_s"] = round(time.perf_counter() - start, 1)
    import json

    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    (out / "results.md").write_text(markdown(results) + f"\nWall time: {results['wall_s']:.0f} s with {jobs} "
                                    f"worker(s).\n")
    (out / "command.txt").write_text(command + "\n")
    plot(objects, out / "cdf.png")
    return results


__all__ = ["FULL", "GROUP_TYPES", "QUICK", "Config", "Task", "run", "run_object", "tasks_for"]
