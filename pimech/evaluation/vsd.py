"""VSD, the Visible Surface Discrepancy, as bop_toolkit's ``pose_error.vsd`` defines it
(``bop_toolkit_lib/visibility.py``, BOP19's visibility).

The model is rendered in both poses as distance images (distance to the camera
centre, 0 where it is not seen) by Open3D's raycasting, one ray per pixel
centre, within the box that the model's projection can cover. With the test
image's distances ``D`` (its depth image turned into distances):

* a rendered pixel ``d > 0`` is visible when ``d − D ≤ δ`` or ``D = 0``
  (no measurement); the estimate's mask also takes the pixels it covers where
  the ground truth is visible;
* over the union ``U`` of both masks and their intersection ``I``,
  ``VSD(τ) = (#{p ∈ I : |d_est − d_gt| / diameter ≥ τ} + |U \\ I|) / |U|``,
  1 when ``U`` is empty.
"""

from __future__ import annotations

import functools
import io
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from PIL import Image, UnidentifiedImageError

from .._open3d import load_open3d
from ..errors import PoseError
from ..files import read_regular
from ..io import LOADERS, MAX_FILE_BYTES, Assets

#: A depth image is refused past this many pixels (a 16k x 16k image is 512 MB as uint16).
MAX_DEPTH_PIXELS = 1 << 28


class File(NamedTuple):
    """A file's name (for messages and its format) and bytes: what a VSD task carries, so that
    workers (a Dask cluster's too) need no access to the dataset's folder."""

    name: str
    data: bytes


def distances_of_depth(depth: NDArray[np.float64], camera: NDArray[np.float64]) -> NDArray[np.float64]:
    """A depth image (z, mm) as distances to the camera centre (bop_toolkit's
    ``depth_im_to_dist_im_fast``)."""
    h, w = depth.shape
    u = (np.arange(w) - camera[0, 2]) / camera[0, 0]
    v = (np.arange(h) - camera[1, 2]) / camera[1, 1]
    return depth * np.sqrt(u[None, :] ** 2 + v[:, None] ** 2 + 1.0)


def read_file(path: Path, what: str) -> File:
    """A file that VSD needs (a test image's depth, a model), named where it is missing."""
    if not path.is_file():
        raise PoseError(str(path), f"is missing (VSD needs {what})")
    return File(str(path), read_regular(path, MAX_FILE_BYTES, str(path), error=PoseError))


def read_depth(file: File, scale: float) -> NDArray[np.float64]:
    """A BOP depth image (16-bit PNG or TIFF) in mm: its values times ``depth_scale``."""
    try:
        with Image.open(io.BytesIO(file.data)) as image:
            if image.width * image.height > MAX_DEPTH_PIXELS:
                raise PoseError(file.name, f"has {image.width} x {image.height} pixels, more than VSD reads")
            depth = np.asarray(image, dtype=np.float64)
    except UnidentifiedImageError:
        raise PoseError(file.name, "is not a readable depth image (no image format PIL knows)") from None
    except (OSError, ValueError) as exc:
        raise PoseError(file.name, f"is not a readable depth image ({str(exc)[:60]})") from None
    if depth.ndim != 2:
        raise PoseError(file.name, "is not a one-channel depth image")
    return depth * scale


#: Models whose raycasting scenes a process keeps: each VSD task carries its models' bytes, and
#: parsing a model and building its scene costs more than receiving it again.
SCENES_KEPT = 16


@functools.lru_cache(maxsize=SCENES_KEPT)
def _model_scene(file: File) -> tuple[Any, NDArray[np.float64]]:
    """The raycasting scene of a model file (by its name and content), and its box's corners."""
    o3d = load_open3d()
    raw = LOADERS[Path(file.name).suffix.lower().lstrip(".")].read(file.data, file.name, Assets())
    if raw.faces is None:
        raise PoseError(file.name, "is a point cloud: VSD renders meshes")
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(raw.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(raw.faces, np.uint32)))
    lo, hi = raw.vertices.min(axis=0), raw.vertices.max(axis=0)
    return scene, np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


class Renderer:
    """Distance images of models (one raycasting scene per model, made on first use)."""

    def __init__(self, models: dict[int, File]) -> None:
        self._o3d = load_open3d()
        self._files = models

    def _model(self, obj: int) -> tuple[Any, NDArray[np.float64]]:
        file = self._files.get(obj)
        if file is None:
            raise PoseError(str(obj), "has no model to render for VSD")
        return _model_scene(file)

    def box(self, obj: int, r: NDArray[np.float64], t: NDArray[np.float64], camera: NDArray[np.float64],
            shape: tuple[int, int]) -> tuple[int, int, int, int]:
        """``(u0, v0, u1, v1)``: the pixels the model's bounding box covers (clipped to the image)."""
        x = self._model(obj)[1] @ r.T + t
        if (x[:, 2] <= 1e-6).any():  # behind or through the camera: the whole image
            return 0, 0, shape[1], shape[0]
        uv = (x @ camera.T)[:, :2] / (x @ camera.T)[:, 2:3]
        u0, v0 = np.floor(uv.min(axis=0)).astype(int) - 1
        u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + 2
        return max(0, u0), max(0, v0), min(shape[1], max(0, u1)), min(shape[0], max(0, v1))

    def distances(self, obj: int, r: NDArray[np.float64], t: NDArray[np.float64], camera: NDArray[np.float64],
                  box: tuple[int, int, int, int]) -> NDArray[np.float64]:
        """The model's distance image in the pose ``(r, t)`` over ``box`` (0 where not seen)."""
        u0, v0, u1, v1 = box
        if u1 <= u0 or v1 <= v0:
            return np.zeros((max(0, v1 - v0), max(0, u1 - u0)))
        u, v = np.meshgrid(np.arange(u0, u1, dtype=np.float64), np.arange(v0, v1, dtype=np.float64))
        rays = np.stack([(u - camera[0, 2]) / camera[0, 0], (v - camera[1, 2]) / camera[1, 1], np.ones_like(u)], -1)
        rays /= np.linalg.norm(rays, axis=2, keepdims=True)
        # Rays into the model's frame: the camera centre at -Rᵀt, directions turned by Rᵀ.
        origin = -r.T @ t
        directions = rays.reshape(-1, 3) @ r
        cast = np.concatenate([np.broadcast_to(origin, directions.shape), directions], axis=1).astype(np.float32)
        hit = self._model(obj)[0].cast_rays(self._o3d.core.Tensor(cast))["t_hit"].numpy().astype(np.float64)
        hit[~np.isfinite(hit)] = 0.0
        return hit.reshape(u.shape)


def vsd(test: NDArray[np.float64], est: NDArray[np.float64], gt: NDArray[np.float64], delta: float,
        taus: NDArray[np.float64], diameter: float) -> NDArray[np.float64]:
    """VSD per ``tau`` of the distance images ``est`` and ``gt`` against ``test``, all over the
    same pixels (see the module's text)."""
    visib_gt = ((gt - test <= delta) | (test == 0)) & (gt > 0)
    visib_est = (((est - test <= delta) | (test == 0)) & (est > 0)) | (visib_gt & (est > 0))
    inter, union = visib_gt & visib_est, visib_gt | visib_est
    count = int(union.sum())
    if count == 0:
        return np.ones(len(taus))
    dists = np.abs(gt[inter] - est[inter]) / diameter
    missed = count - int(inter.sum())
    return ((dists[None, :] >= taus[:, None]).sum(axis=1) + missed) / count
