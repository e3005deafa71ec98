"""BOP 2024/2025 scores of one results file: 6D detection as bop_toolkit's ``eval_bop24_pose.py``
computes it (``eval_calc_errors.py`` and ``eval_calc_scores.py`` in detection mode,
``pose_matching.py``, ``score.calc_pose_detection_scores``), with symmetric errors exact by
default.

Of each image, at most :data:`~pimech.error_table.MAX_ESTIMATES_PER_IMAGE` estimates count,
those of highest score (``inout.load_bop_results``). Every ground truth of a target image
(``test_targets_bop24.json`` names images) is matched, whatever its visibility: per image and
object, estimates by decreasing score each take the unmatched ground truth of smallest error
below the threshold. A ground truth less visible than ``visib_gt_min`` is then ignored, and so is
the estimate matched to it; an estimate of an object that the image does not hold is not scored.
Per object and threshold, the estimates ranked by score make a precision-recall curve over the
object's visible ground truths, whose AP is COCO's 101-point interpolation
(``score.calc_ap``); an error's mAP is the mean over thresholds, then over the objects that have
a visible ground truth. MSSD is infinite where the centres are a diameter apart or more (the
toolkit's bounding-sphere test). ``bop24_mAP`` is the mean of MSSD's and MSPD's mAP,
``bop25_mAP`` MSSD's, ``bop25_mAP_mm`` that of MSSD in millimetres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..datasets.collection import progress_bar
from ..datasets.engine import Engine, LocalEngine
from ..error_table import DETECTION_ERRORS, VISIB_GT_MIN
from ..metrics import Symmetries
from .dataset import EvalDataset
from .results import Estimates
from .scoring import Pairs, compute_errors, greedy_matches, runs

#: COCO's recall points of the interpolated precision (``score.calc_ap``).
RECALL_POINTS = np.linspace(0.0, 1.0, 101)


@dataclass
class DetectionScores:
    """BOP 2024/2025's scores of one results file (see :meth:`to_dict`)."""

    name: str
    precisions: dict[str, dict[int, NDArray[np.float64]]]  # per error, per object: (T,) AP per threshold
    targets: int  # visible ground truths of the target images
    estimates: int
    scored: int  # estimates kept and met with a ground truth of their object
    time_per_image: float
    pairs: Pairs
    visible: NDArray[np.bool_]  # (P,) the pair's ground truth is visible enough to count

    def mean_ap(self, name: str) -> float:
        """The error's mAP: over thresholds, then over objects (0 where no object counts)."""
        per_object = self.precisions[name]
        return float(np.mean([ap.mean() for ap in per_object.values()])) if per_object else 0.0

    def to_dict(self) -> dict[str, Any]:
        """bop_toolkit's names (``scores_bop24.json``), per object too."""
        out: dict[str, Any] = {"results": self.name}
        out.update({f"bop24_mAP_{name}": self.mean_ap(name) for name in DETECTION_ERRORS})
        out["bop24_mAP"] = float(np.mean([self.mean_ap("mssd"), self.mean_ap("mspd")]))
        out["bop25_mAP"] = self.mean_ap("mssd")
        out["bop25_mAP_mm"] = self.mean_ap("mssd_mm")
        out["bop24_average_time_per_image"] = self.time_per_image
        objects = sorted({o for per in self.precisions.values() for o in per})
        out["precisions"] = {name: [float(np.mean([per[o][k] for o in objects])) if objects else 0.0
                                    for k in range(len(DETECTION_ERRORS[name].thresholds))]
                             for name, per in self.precisions.items()}
        out["thresholds"] = {name: list(e.thresholds) for name, e in DETECTION_ERRORS.items()}
        out["objects"] = {str(o): {f"bop24_mAP_{name}": float(per[o].mean()) for name, per in self.precisions.items()}
                          for o in objects}
        out["counts"] = {"targets": self.targets, "estimates": self.estimates, "scored": self.scored}
        return out

    def summary(self) -> str:
        parts = ", ".join(f"mAP_{name} {self.mean_ap(name):.4f}" for name in DETECTION_ERRORS)
        return f"{parts} ({self.targets} visible ground truths, {self.estimates} estimates, {self.scored} scored)"


def capped(estimates: Estimates, cap: int) -> NDArray[np.int64]:
    """The rows that count: of each image, the ``cap`` estimates of highest score (ties in file
    order, as the toolkit's stable sort)."""
    order = np.lexsort((np.arange(len(estimates)), -estimates.score, estimates.im_id, estimates.scene_id))
    keys = np.stack([estimates.scene_id, estimates.im_id], axis=1)[order]
    rank = np.zeros(len(order), dtype=np.int64)
    for s, e in runs(keys):
        rank[s:e] = np.arange(e - s)
    return np.sort(order[rank < cap])


def _pairs(estimates: Estimates, rows: NDArray[np.int64], dataset: EvalDataset, visib_gt_min: float
           ) -> tuple[Pairs, NDArray[np.bool_], dict[int, int]]:
    """Every kept estimate against every ground truth of its object in its target image, image by
    image in the targets' order, estimates in file order; which pairs' ground truths are
    visible; the visible ground truths per object."""
    groups: dict[tuple[int, int, int], list[int]] = {}
    for row in rows.tolist():
        groups.setdefault((int(estimates.scene_id[row]), int(estimates.im_id[row]), int(estimates.obj_id[row])),
                          []).append(row)
    table: list[tuple[int, int, int, int, int]] = []
    visible: list[bool] = []
    pose_r, pose_t, cameras, scales, widths = [], [], [], [], []
    counts: dict[int, int] = {}
    scenes: dict[int, Any] = {}
    for scene, image in dataset.detection_images.tolist():
        if scene not in scenes:
            scenes[scene] = dataset.scene(scene)  # its three files, read once
        truth = dataset.image_truth(scenes[scene], scene, image)
        seen = truth.visib_fract >= visib_gt_min
        for g, obj in enumerate(truth.obj_id.tolist()):
            counts[obj] = counts.get(obj, 0) + int(seen[g])
            met = groups.get((scene, image, obj), [])
            table.extend((est, scene, image, g, obj) for est in met)
            visible.extend([bool(seen[g])] * len(met))
            pose_r.extend([truth.rotation[g]] * len(met))
            pose_t.extend([truth.translation[g]] * len(met))
            cameras.extend([truth.camera] * len(met))
            scales.extend([truth.depth_scale] * len(met))
            widths.extend([truth.image_width] * len(met))
    t = np.array(table, dtype=np.int64).reshape(-1, 5)
    pairs = Pairs(t[:, 0], t[:, 1], t[:, 2], t[:, 3], t[:, 4], np.ones(len(t), dtype=bool),
                  np.array(pose_r, dtype=np.float64).reshape(-1, 3, 3),
                  np.array(pose_t, dtype=np.float64).reshape(-1, 3),
                  np.array(cameras, dtype=np.float64).reshape(-1, 3, 3), np.array(scales, dtype=np.float64),
                  np.array(widths, dtype=np.float64))
    return pairs, np.array(visible, dtype=bool), counts


def _with_millimetres(pairs: Pairs, estimates: Estimates, dataset: EvalDataset) -> None:
    """MSSD in mm beside MSSD over the diameter, both infinite where the centres are a diameter
    apart (``eval_calc_errors``: bounding spheres that do not overlap)."""
    diameter = np.array([dataset.diameter(int(o)) for o in pairs.obj_id], dtype=np.float64)
    apart = np.linalg.norm(estimates.translation[pairs.estimate] - pairs.gt_translation, axis=1) >= diameter
    mssd = np.where(apart, np.inf, pairs.errors["mssd"])
    pairs.errors["mssd"], pairs.errors["mssd_mm"] = mssd, mssd * diameter
    pairs.errors = {name: pairs.errors[name] for name in DETECTION_ERRORS}


def coco_ap(recall: NDArray[np.float64], precision: NDArray[np.float64]) -> float:
    """``score.calc_ap``: the mean over :data:`RECALL_POINTS` of the largest precision at a
    recall at least that high, the curve closed by (0, 0) and (1, 0)."""
    r = np.r_[0.0, recall, 1.0]
    p = np.r_[0.0, precision, 0.0]
    order = np.argsort(r, kind="stable")
    best_after = np.maximum.accumulate(p[order][::-1])[::-1]
    return float(best_after[np.searchsorted(r[order], RECALL_POINTS, side="left")].mean())


def _precisions(pairs: Pairs, visible: NDArray[np.bool_], matched: NDArray[np.bool_], estimates: Estimates,
                counts: dict[int, int]) -> dict[int, NDArray[np.float64]]:
    """Per object with a visible ground truth: its AP at each threshold (a row of ``matched``)."""
    rows, first, inverse = np.unique(pairs.estimate, return_index=True, return_inverse=True)
    obj = estimates.obj_id[rows]
    # The toolkit ranks by score, ties in the order it meets them: image by image in the targets'
    # order, then file order; the order of each estimate's first pair (:func:`_pairs` makes them so).
    rank = np.lexsort((first, -estimates.score[rows]))
    true = np.zeros((len(matched), len(rows)), dtype=bool)
    ignored = np.zeros_like(true)
    for k, m in enumerate(matched):
        true[k, inverse[m & visible]] = True
        ignored[k, inverse[m & ~visible]] = True
    out: dict[int, NDArray[np.float64]] = {}
    for o in sorted(k for k, n in counts.items() if n > 0):
        ranked = rank[obj[rank] == o]
        aps = np.empty(len(matched))
        for k in range(len(matched)):
            hits = true[k, ranked[~ignored[k, ranked]]]
            tp = np.cumsum(hits)
            fp = np.cumsum(~hits)
            aps[k] = coco_ap(tp / counts[o], tp / np.maximum(tp + fp, 1))
        out[o] = aps
    return out


def score_detection(estimates: Estimates, dataset: EvalDataset, symmetries: Callable[[int], Symmetries],
                    cap: int, visib_gt_min: float = VISIB_GT_MIN, time_per_image: float = -1.0,
                    progress: bool = False, engine: Engine | None = None) -> DetectionScores:
    """BOP 2024/2025's scores of ``estimates`` on ``dataset`` (at most ``cap`` estimates an
    image), the errors computed on ``engine`` (default: in this process)."""
    rows = capped(estimates, cap)
    pairs, visible, counts = _pairs(estimates, rows, dataset, visib_gt_min)
    bar = progress_bar(len(pairs.estimate) * 2, "error") if progress else None
    try:
        compute_errors(pairs, estimates, dataset, ["mssd", "mspd"], symmetries, 0.0, bar, engine or LocalEngine(1))
    finally:
        if bar is not None:
            bar.close()
    _with_millimetres(pairs, estimates, dataset)
    precisions = {}
    for name, kind in DETECTION_ERRORS.items():
        matched = greedy_matches(pairs, pairs.errors[name][None, :], kind.thresholds, estimates)
        precisions[name] = _precisions(pairs, visible, matched, estimates, counts)
    return DetectionScores(estimates.name, precisions, sum(counts.values()), len(estimates),
                           len(np.unique(pairs.estimate)), time_per_image, pairs, visible)
