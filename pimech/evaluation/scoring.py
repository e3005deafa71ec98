"""BOP19 scores of one results file: errors, matching and recalls as bop_toolkit's
``eval_bop19_pose.py`` computes them (``eval_calc_errors.py``, ``eval_calc_scores.py``,
``pose_matching.py``, ``score.py``), with symmetric errors exact by default.

Per target (scene, image, object, ``inst_count``), the ``inst_count``
estimates of highest score (ties in file order) meet every ground truth of
that object in the image. A ground truth is valid when its object is a target
of the image and ``visib_fract ≥ visib_gt_min`` (a negative ``visib_gt_min``:
the ``inst_count`` most visible ones instead). Per error threshold, estimates
are matched greedily by decreasing score, each to the valid, unmatched ground
truth of smallest error below the threshold (the first one on ties); the
recall is the matched ground truths over the valid ones, and an error's
average recall is the mean over its thresholds (for VSD, over its thresholds
at each tolerance τ). MSSD is normalised by the object's diameter, MSPD by
640 / image width (:mod:`.vsd` for VSD).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..datasets.collection import progress_bar
from ..datasets.engine import Engine, LocalEngine, NamedTask
from ..error_table import ERRORS, VISIB_GT_MIN, VSD_DELTA, VSD_TAUS
from ..metrics import CHUNK, Symmetries
from .dataset import EvalDataset, ImageTruth
from .results import Estimates
from .vsd import File, read_file

#: What computes each error: :mod:`.tasks`, loaded where the engine runs them.
GEOMETRIC_TASK = NamedTask("pimech.evaluation.tasks", "geometric_errors")
VSD_TASK = NamedTask("pimech.evaluation.tasks", "vsd_errors")
#: What a worker imports before its first task.
EVALUATION_PRELOAD = ("pimech.evaluation.tasks",)
#: Pairs a task: enough to pay its hand-off to a worker (its arrays; for VSD its depth images
#: and models, a few MB), few enough that a dataset's pairs spread over the workers. MSSD and
#: MSPD take about 1 ms a pair, VSD about 10.
GEOMETRIC_TASK_PAIRS = 2048
VSD_TASK_PAIRS = 256


@dataclass
class Pairs:
    """Every (estimate, ground truth) pair that is scored, one row each: the estimate's row in
    the results file, the ground truth's scene, image and index, its object and validity, its
    pose (``gt_rotation`` (P, 3, 3), ``gt_translation`` (P, 3)), the image's camera (P, 3, 3),
    depth scale and width, and each error (normalised)."""

    estimate: NDArray[np.int64]
    scene_id: NDArray[np.int64]
    im_id: NDArray[np.int64]
    gt_id: NDArray[np.int64]
    obj_id: NDArray[np.int64]
    valid: NDArray[np.bool_]
    gt_rotation: NDArray[np.float64]
    gt_translation: NDArray[np.float64]
    camera: NDArray[np.float64]
    depth_scale: NDArray[np.float64]
    image_width: NDArray[np.float64]
    errors: dict[str, NDArray[np.float64]] = field(default_factory=dict)


@dataclass
class Scores:
    """BOP19's scores of one results file (see :meth:`to_dict`)."""

    name: str
    recalls: dict[str, NDArray[np.float64]]  # per error: (T,) recall per threshold
    object_recalls: dict[str, dict[int, NDArray[np.float64]]]
    targets: int
    estimates: int
    scored: int
    time_per_image: float
    pairs: Pairs

    def to_dict(self) -> dict[str, Any]:
        """bop_toolkit's names: ``bop19_average_recall_<error>`` per error (and
        ``bop19_average_recall`` where every error of BOP19 was scored), per object too."""
        out: dict[str, Any] = {"results": self.name}
        for name, recall in self.recalls.items():
            out[f"bop19_average_recall_{name}"] = float(recall.mean())
        if set(self.recalls) >= {"vsd", "mssd", "mspd"}:
            out["bop19_average_recall"] = float(np.mean([self.recalls[e].mean() for e in ("vsd", "mssd", "mspd")]))
        out["bop19_average_time_per_image"] = self.time_per_image
        out["recalls"] = {name: [float(x) for x in r] for name, r in self.recalls.items()}
        out["thresholds"] = {name: [[tau, th] for tau in VSD_TAUS for th in ERRORS[name].thresholds] if name == "vsd"
                             else list(ERRORS[name].thresholds) for name in self.recalls}
        objects = sorted({o for per in self.object_recalls.values() for o in per})
        out["objects"] = {str(o): {f"bop19_average_recall_{name}": float(per[o].mean())
                                   for name, per in self.object_recalls.items()} for o in objects}
        out["counts"] = {"targets": self.targets, "estimates": self.estimates, "scored": self.scored}
        return out

    def summary(self) -> str:
        averages = ", ".join(f"AR_{name} {r.mean():.4f}" for name, r in self.recalls.items())
        return f"{averages} ({self.targets} targets, {self.estimates} estimates, {self.scored} scored)"


def runs(keys: NDArray[np.int64]) -> list[tuple[int, int]]:
    """``(start, end)`` of each run of equal rows of sorted ``keys`` (N, k)."""
    if not len(keys):
        return []
    starts = np.flatnonzero(np.r_[True, (keys[1:] != keys[:-1]).any(axis=1)])
    return list(zip(starts.tolist(), np.r_[starts[1:], len(keys)].tolist(), strict=True))


def _top_estimates(estimates: Estimates, targets: NDArray[np.int64]) -> dict[tuple[int, int, int], list[int]]:
    """Per target (scene, image, object): the rows of its ``inst_count`` best estimates, by
    decreasing score, ties in file order (Python's stable sort, as the toolkit's)."""
    order = np.lexsort((np.arange(len(estimates)), -estimates.score, estimates.obj_id, estimates.im_id,
                        estimates.scene_id))
    keys = np.stack([estimates.scene_id, estimates.im_id, estimates.obj_id], axis=1)[order]
    groups = {tuple(int(x) for x in keys[s]): order[s:e] for s, e in runs(keys)}
    wanted = {(int(s), int(i), int(o)): int(n) for s, i, o, n in targets}
    return {key: groups[key][:n].tolist() for key, n in wanted.items() if key in groups}


def _valid(truth: ImageTruth, wanted: dict[int, int], visib_gt_min: float) -> NDArray[np.bool_]:
    """Which ground truths of an image count (see the module's text)."""
    targeted = np.isin(truth.obj_id, list(wanted))
    if visib_gt_min >= 0:
        return targeted & (truth.visib_fract >= visib_gt_min)
    valid = np.zeros(len(truth.obj_id), dtype=bool)
    left = dict(wanted)
    for g in sorted(range(len(truth.obj_id)), key=lambda i: -truth.visib_fract[i]):
        obj = int(truth.obj_id[g])
        if left.get(obj, 0) > 0:
            valid[g], left[obj] = True, left[obj] - 1
    return valid


def _pairs(estimates: Estimates, dataset: EvalDataset, top: dict[tuple[int, int, int], list[int]],
           visib_gt_min: float) -> tuple[Pairs, dict[tuple[int, int], int]]:
    """The pairs to score, and the valid ground truths per (scene, object)."""
    rows: list[tuple[int, int, int, int, int, bool]] = []
    truths: list[tuple[ImageTruth, int]] = []  # each image's truths and its pairs' count
    valid_count: dict[tuple[int, int], int] = {}
    by_scene: dict[int, dict[int, dict[int, int]]] = {}
    for s, i, o, n in dataset.targets.tolist():
        by_scene.setdefault(s, {}).setdefault(i, {})[o] = n
    for scene, by_image in sorted(by_scene.items()):
        images = dataset.scene(scene)
        for image, wanted in sorted(by_image.items()):
            truth, before = dataset.image_truth(images, scene, image), len(rows)
            valid = _valid(truth, wanted, visib_gt_min)
            for g, obj in enumerate(truth.obj_id.tolist()):
                valid_count[(scene, obj)] = valid_count.get((scene, obj), 0) + int(valid[g])
                rows.extend((est, scene, image, g, obj, bool(valid[g])) for est in top.get((scene, image, obj), []))
            truths.append((truth, len(rows) - before))
    table = np.array([r[:5] for r in rows], dtype=np.int64).reshape(-1, 5)
    gt = table[:, 3]

    def per_pair(name: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
        """A field of the pairs' images, one row per pair."""
        parts = [np.broadcast_to(np.asarray(getattr(t, name), float), (n, *shape)) for t, n in truths]
        return np.concatenate(parts) if parts else np.zeros((0, *shape))

    starts = np.repeat(np.cumsum([0] + [len(t.obj_id) for t, _ in truths])[:-1], [n for _, n in truths])
    rotations = np.concatenate([t.rotation for t, _ in truths]) if truths else np.zeros((0, 3, 3))
    translations = np.concatenate([t.translation for t, _ in truths]) if truths else np.zeros((0, 3))
    pairs = Pairs(table[:, 0], table[:, 1], table[:, 2], gt, table[:, 4], np.array([r[5] for r in rows], dtype=bool),
                  rotations[starts + gt].reshape(-1, 3, 3), translations[starts + gt].reshape(-1, 3),
                  per_pair("camera", (3, 3)), per_pair("depth_scale", ()), per_pair("image_width", ()))
    return pairs, valid_count


def _geometric_tasks(pairs: Pairs, estimates: Estimates, dataset: EvalDataset, kinds: list[str],
                     symmetries: Callable[[int], Symmetries]) -> Iterator[tuple[NDArray[np.int64], tuple[Any, ...]]]:
    """``(rows, args)`` of :func:`.tasks.geometric_errors`: per object, batches of its pairs."""
    for obj in np.unique(pairs.obj_id).tolist():
        rows = np.flatnonzero(pairs.obj_id == obj)
        pts, sym, diameter = dataset.points(obj), symmetries(obj), dataset.diameter(obj)
        step = max(1, min(GEOMETRIC_TASK_PAIRS, CHUNK // max(1, len(pts))))
        for start in range(0, len(rows), step):
            r = rows[start:start + step]
            e = pairs.estimate[r]
            yield r, (kinds, estimates.rotation[e], estimates.translation[e], pairs.gt_rotation[r],
                      pairs.gt_translation[r], pairs.camera[r], pts, sym, diameter, pairs.image_width[r])


def _vsd_tasks(pairs: Pairs, estimates: Estimates, dataset: EvalDataset, delta: float
               ) -> Iterator[tuple[NDArray[np.int64], tuple[Any, ...]]]:
    """``(rows, args)`` of :func:`.tasks.vsd_errors`: whole images' pairs, about
    :data:`VSD_TASK_PAIRS` a task, with their depth images and models (each file read once
    here; models_eval's, as bop_toolkit renders)."""
    order = np.lexsort((pairs.im_id, pairs.scene_id))
    keys = np.stack([pairs.scene_id, pairs.im_id], axis=1)[order]
    models: dict[int, File] = {}
    images: list[NDArray[np.int64]] = []
    depths: list[File] = []
    taken = 0  # the pairs of ``images``

    def task() -> tuple[NDArray[np.int64], tuple[Any, ...]]:
        r = np.concatenate(images)
        objs = pairs.obj_id[r]
        present = np.unique(objs).tolist()
        for o in present:
            if o not in models and o in dataset.model_paths:
                models[o] = read_file(dataset.model_paths[o], f"the model of object {o}")
        used = {o: models[o] for o in present if o in models}
        e = pairs.estimate[r]
        image = np.repeat(np.arange(len(images)), [len(i) for i in images])
        return r, (used, list(depths), image, objs, estimates.rotation[e], estimates.translation[e],
                   pairs.gt_rotation[r], pairs.gt_translation[r], pairs.camera[r], pairs.depth_scale[r],
                   {o: dataset.diameter(o) for o in used}, delta)

    for s, e in runs(keys):
        scene, image = keys[s].tolist()
        images.append(order[s:e])
        depths.append(read_file(dataset.depth_path(scene, image), "the test image's depth"))
        taken += e - s
        if taken >= VSD_TASK_PAIRS:
            yield task()
            images, depths, taken = [], [], 0
    if images:
        yield task()


def compute_errors(pairs: Pairs, estimates: Estimates, dataset: EvalDataset, kinds: list[str],
            symmetries: Callable[[int], Symmetries], vsd_delta: float, bar: Any, engine: Engine) -> None:
    """Each error of every pair, as tasks on ``engine``; ``bar`` counts pairs done, per error."""
    for name in kinds:
        pairs.errors[name] = np.zeros((len(pairs.estimate), len(VSD_TAUS)) if name == "vsd" else len(pairs.estimate))
    geometric = [k for k in kinds if k != "vsd"]
    runs = []
    if geometric:
        runs.append((GEOMETRIC_TASK, _geometric_tasks(pairs, estimates, dataset, geometric, symmetries)))
    if "vsd" in kinds:
        runs.append((VSD_TASK, _vsd_tasks(pairs, estimates, dataset, vsd_delta)))
    for task, items in runs:
        for rows, result, error in engine.map_unordered(task, items):
            if error is not None:
                raise error
            for name, values in result.items():
                pairs.errors[name][rows] = values
            if bar is not None:
                bar.update(len(rows) * len(result))


def greedy_matches(pairs: Pairs, errors: NDArray[np.float64], thresholds: tuple[float, ...], estimates: Estimates
           ) -> NDArray[np.bool_]:
    """``(C T, P)``: which pairs are matches by each of the ``errors`` (C, P) at each threshold
    (greedy, see the module's text), every row at once: a group of one pair matches where its
    error is under the threshold, a larger group's estimates take, in rank order, their least
    erring ground truth not taken yet (the first of equal ones)."""
    rows = len(errors) * len(thresholds)
    err = np.repeat(errors, len(thresholds), axis=0)
    below = (err < np.tile(thresholds, len(errors))[:, None]) & pairs.valid[None, :]
    matched = np.zeros_like(below)
    # One group per (scene, image, object): its pairs ordered by the estimate's rank, then gt.
    score = estimates.score[pairs.estimate]
    order = np.lexsort((pairs.gt_id, pairs.estimate, -score, pairs.obj_id, pairs.im_id, pairs.scene_id))
    groups = np.array(runs(np.stack([pairs.scene_id, pairs.im_id, pairs.obj_id], axis=1)[order]),
                      dtype=np.int64).reshape(-1, 2)
    alone = order[groups[groups[:, 1] - groups[:, 0] == 1, 0]]
    matched[:, alone] = below[:, alone]
    every = np.arange(rows)
    for s, e in groups[groups[:, 1] - groups[:, 0] > 1].tolist():
        group = order[s:e]
        gt = pairs.gt_id[group]
        taken = np.zeros((rows, int(gt.max()) + 1), dtype=bool)
        for a, b in runs(pairs.estimate[group][:, None]):
            ks, g = group[a:b], gt[a:b]
            open_ = below[:, ks] & ~taken[:, g]
            pick = np.where(open_, err[:, ks], np.inf).argmin(axis=1)
            found = open_[every, pick]
            matched[every[found], ks[pick[found]]] = True
            taken[every[found], g[pick[found]]] = True
    return matched


def score(estimates: Estimates, dataset: EvalDataset, kinds: list[str], symmetries: Callable[[int], Symmetries],
          visib_gt_min: float = VISIB_GT_MIN, time_per_image: float = -1.0, vsd_delta: float = VSD_DELTA,
          progress: bool = False, engine: Engine | None = None) -> Scores:
    """BOP19's recalls of ``estimates`` on ``dataset`` for the errors ``kinds``, computed on
    ``engine`` (default: in this process; ``progress``: a bar of the pairs' errors on a terminal)."""
    top = _top_estimates(estimates, dataset.targets)
    pairs, valid_count = _pairs(estimates, dataset, top, visib_gt_min)
    bar = progress_bar(len(pairs.estimate) * len(kinds), "error") if progress else None
    try:
        compute_errors(pairs, estimates, dataset, kinds, symmetries, vsd_delta, bar, engine or LocalEngine(1))
    finally:
        if bar is not None:
            bar.close()
    targets = sum(valid_count.values())
    objects = sorted({o for _, o in valid_count})
    per_object_targets = {o: sum(n for (_, obj), n in valid_count.items() if obj == o) for o in objects}
    recalls, object_recalls = {}, {}
    for name in kinds:
        thresholds = ERRORS[name].thresholds
        errors = pairs.errors[name]
        columns = errors.T if name == "vsd" else errors[None, :]  # VSD: one error per tolerance
        matched = greedy_matches(pairs, columns, thresholds, estimates)
        matched &= pairs.valid[None, :]
        recalls[name] = matched.sum(axis=1) / targets if targets else np.zeros(len(matched))
        object_recalls[name] = {
            o: (matched[:, pairs.obj_id == o].sum(axis=1) / per_object_targets[o] if per_object_targets[o]
                else np.zeros(len(matched))) for o in objects}
    return Scores(estimates.name, recalls, object_recalls, targets, len(estimates),
                  sum(len(v) for v in top.values()), time_per_image, pairs)
