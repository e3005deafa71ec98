"""The errors of ``pimech bop eval`` as tasks for an engine (:mod:`pimech.datasets.engine`):
module-level functions of arrays and bytes, so that local workers and a Dask cluster's run
them alike, without access to the dataset's folder. Workers import this module before their
first task (``--preload pimech.evaluation.tasks`` for Dask's)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..error_table import MSPD_REFERENCE_WIDTH, VSD_TAUS
from ..metrics import Symmetries, mspd, mssd
from .vsd import File, Renderer, distances_of_depth, read_depth, vsd


def geometric_errors(kinds: Sequence[str], est_r: NDArray[np.float64], est_t: NDArray[np.float64],
                     gt_r: NDArray[np.float64], gt_t: NDArray[np.float64], camera: NDArray[np.float64],
                     points: NDArray[np.float64], symmetries: Symmetries, diameter: float,
                     image_width: NDArray[np.float64] | float) -> dict[str, NDArray[np.float64]]:
    """MSSD (over the diameter) and MSPD (in pixels of a 640-pixel-wide image) of P pairs of
    one object, those of ``kinds``: poses (P, 3, 3) and (P, 3), cameras (P, 3, 3), their images'
    widths (P,)."""
    out = {}
    if "mssd" in kinds:
        out["mssd"] = mssd(est_r, est_t, gt_r, gt_t, points, symmetries) / diameter
    if "mspd" in kinds:
        out["mspd"] = mspd(est_r, est_t, gt_r, gt_t, camera, points, symmetries) * MSPD_REFERENCE_WIDTH / image_width
    return out


def vsd_errors(models: dict[int, File], depths: Sequence[File], image: NDArray[np.int64], obj: NDArray[np.int64],
               est_r: NDArray[np.float64], est_t: NDArray[np.float64], gt_r: NDArray[np.float64],
               gt_t: NDArray[np.float64], camera: NDArray[np.float64], depth_scale: NDArray[np.float64],
               diameters: dict[int, float], delta: float) -> dict[str, NDArray[np.float64]]:
    """VSD per tolerance τ, ``(P, T)``, of P pairs ordered by image: pair ``k`` is of the
    test image ``depths[image[k]]``, object ``obj[k]`` rendered from ``models``."""
    renderer = Renderer(models)
    taus = np.asarray(VSD_TAUS)
    out = np.empty((len(obj), len(taus)))
    current, test = -1, np.zeros((0, 0))
    for k in range(len(obj)):
        if image[k] != current:
            current = int(image[k])
            test = distances_of_depth(read_depth(depths[current], float(depth_scale[k])), camera[k])
        o, poses = int(obj[k]), ((est_r[k], est_t[k]), (gt_r[k], gt_t[k]))
        boxes = [renderer.box(o, r, t, camera[k], test.shape) for r, t in poses]
        box = (min(b[0] for b in boxes), min(b[1] for b in boxes), max(b[2] for b in boxes), max(b[3] for b in boxes))
        est, gt = (renderer.distances(o, r, t, camera[k], box) for r, t in poses)
        out[k] = vsd(test[box[1]:box[3], box[0]:box[2]], est, gt, delta, taus, diameters[o])
    return {"vsd": out}
