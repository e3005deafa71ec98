"""A BOP dataset as its evaluation reads it: targets, ground truths, cameras, models.

The layout is BOP's (``docs/conventions.md`` §7): ``models_eval/`` (or
``models/`` where there is none, as bop_toolkit reads the models of the
errors) with ``models_info.json`` and ``obj_NNNNNN.ply``; ``camera.json``
(the image width that scales MSPD); ``test_targets_bop19.json`` (else every
ground truth is a target) or, for 6D detection, ``test_targets_bop24.json``
(images; else every image of the split); per scene of the split ``scene_gt.json``,
``scene_gt_info.json`` (``visib_fract``) and ``scene_camera.json``
(``cam_K``), or in a dataset of several sensors its evaluation sensor's
(``scene_gt_photoneo.json`` ..., :mod:`.sensors`). Nothing is written inside it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
from numpy.typing import NDArray

from ..bop import model_files
from ..error_table import PROTOCOLS
from ..errors import PimechError, PoseError
from ..files import read_regular
from ..io import LOADERS, MAX_FILE_BYTES, Assets
from .sensors import SceneFiles, scene_files

#: A dataset file is read whole.
MAX_JSON_BYTES = 1 << 30
#: BOP19's and BOP24's lists of targets, at the dataset's root.
TARGETS_FILE = PROTOCOLS["bop19"].targets_file
DETECTION_TARGETS_FILE = PROTOCOLS["bop24"].targets_file


def read_json(path: Path) -> Any:
    """A dataset file's JSON; a missing or malformed file is named."""
    if not path.is_file():
        raise PimechError(str(path), "is missing (a BOP dataset holds it)")
    try:
        return msgspec.json.decode(read_regular(path, MAX_JSON_BYTES, str(path), error=PoseError))
    except (msgspec.DecodeError, msgspec.ValidationError, RecursionError) as exc:
        raise PoseError(str(path), f"is not valid JSON ({str(exc)[:80]})") from None


def read_id_map(path: Path, what: str) -> dict[int, Any]:
    """A dataset file that maps ids (``what``: "object", "image") to entries, by integer id."""
    doc = read_json(path)
    if not isinstance(doc, dict):
        raise PoseError(str(path), f"must map {what} ids to entries")
    try:
        return {int(k): v for k, v in doc.items()}
    except ValueError:
        raise PoseError(str(path), f"must map {what} ids (whole numbers) to entries") from None


def _entry(doc: Any, key: str | int, where: str) -> Any:
    """``doc[key]`` of a dataset file whose top level maps ids to entries."""
    if not isinstance(doc, dict) or key not in doc:
        raise PoseError(where, f"has no entry {key}")
    return doc[key]


def _matrix(value: Any, shape: tuple[int, ...], where: str) -> NDArray[np.float64]:
    try:
        array = np.asarray(value, dtype=np.float64).reshape(shape)
    except (TypeError, ValueError):
        raise PoseError(where, f"must be {int(np.prod(shape))} numbers") from None
    if not np.isfinite(array).all():
        raise PoseError(where, "must be finite numbers")
    return array


@dataclass(frozen=True)
class ImageTruth:
    """The ground truths of one image: ``obj_id`` (G,), ``rotation`` (G, 3, 3), ``translation``
    (G, 3), ``visib_fract`` (G,), the camera ``K`` (3, 3), the depth image's scale (mm per
    unit) and the image's width (pixels: what MSPD's thresholds scale with)."""

    obj_id: NDArray[np.int64]
    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]
    visib_fract: NDArray[np.float64]
    camera: NDArray[np.float64]
    depth_scale: float = 1.0
    image_width: float = 640.0


class EvalDataset:
    """The files of a BOP dataset that an evaluation of split ``split`` reads."""

    def __init__(self, root: str | Path, split: str = "test") -> None:
        self.root, self.split = Path(root), split
        if not self.root.is_dir():
            raise PimechError(str(self.root), "is not a folder")
        self.split_dir = self.root / split
        if not self.split_dir.is_dir():
            raise PimechError(str(self.split_dir), f"is missing: the dataset has no split {split!r}")
        evaluation = self.root / "models_eval"
        self.models_dir = evaluation if evaluation.is_dir() else self.root / "models"
        self._points: dict[int, NDArray[np.float64]] = {}

    @cached_property
    def models_info(self) -> dict[int, dict[str, Any]]:
        path = self.models_dir / "models_info.json"
        if not path.is_file():
            path = self.root / "models" / "models_info.json"
        return read_id_map(path, "object")

    def diameter(self, obj_id: int) -> float:
        entry = self.models_info.get(obj_id)
        if not isinstance(entry, dict) or not isinstance(entry.get("diameter"), int | float) \
                or not entry["diameter"] > 0:
            raise PoseError(f"{self.models_dir / 'models_info.json'}: object {obj_id}",
                            "needs a positive diameter")
        return float(entry["diameter"])

    @cached_property
    def image_width(self) -> float:
        """The width that MSPD's thresholds scale with (BOP: ``camera.json``'s)."""
        path = self.root / "camera.json"
        camera = read_json(path)
        width = camera.get("width") if isinstance(camera, dict) else None
        if not isinstance(width, int | float) or not width > 0:
            raise PoseError(str(path), "needs the image width (a positive number)")
        return float(width)

    @cached_property
    def model_paths(self) -> dict[int, Path]:
        return dict(model_files(self.models_dir))

    def analysis_path(self, obj_id: int) -> Path:
        """The model that ``--symmetries detected`` analyses: the full one of ``models/`` (the
        evaluation models share its frame)."""
        full = self.root / "models"
        paths = dict(model_files(full)) if full.is_dir() else self.model_paths
        if obj_id not in paths:
            raise PoseError(str(full), f"holds no model of object {obj_id}")
        return paths[obj_id]

    def points(self, obj_id: int) -> NDArray[np.float64]:
        """The model's vertices, as bop_toolkit's ``load_ply`` reads them (no clean-up)."""
        if obj_id not in self._points:
            path = self.model_paths.get(obj_id)
            if path is None:
                raise PoseError(str(self.models_dir), f"holds no model of object {obj_id}")
            data = read_regular(path, MAX_FILE_BYTES, str(path), error=PoseError)
            reader = LOADERS[path.suffix.lower().lstrip(".")].read
            self._points[obj_id] = np.asarray(reader(data, str(path), Assets()).vertices, dtype=np.float64)
        return self._points[obj_id]

    @cached_property
    def targets(self) -> NDArray[np.int64]:
        """``(T, 4)`` targets: scene, image, object, instance count; from BOP19's targets file,
        else every ground truth of the split."""
        path = self.root / TARGETS_FILE
        if not path.exists():
            return self._every_truth()
        doc = read_json(path)
        if not isinstance(doc, list):
            raise PoseError(str(path), "must be a list of targets")
        rows = []
        for i, t in enumerate(doc):
            try:
                rows.append([int(t["scene_id"]), int(t["im_id"]), int(t["obj_id"]), int(t["inst_count"])])
            except (TypeError, KeyError, ValueError):
                raise PoseError(f"{path}: target {i}", "needs scene_id, im_id, obj_id and inst_count") from None
        return np.array(rows, dtype=np.int64).reshape(-1, 4)

    @property
    def default_protocol(self) -> str:
        """BOP24 where the dataset holds only BOP24's targets, else BOP19."""
        only_bop24 = (self.root / DETECTION_TARGETS_FILE).exists() and not (self.root / TARGETS_FILE).exists()
        return "bop24" if only_bop24 else "bop19"

    @cached_property
    def detection_images(self) -> NDArray[np.int64]:
        """``(I, 2)`` images (scene, image) of 6D detection, in the order the targets file first
        names them (the toolkit's order); from BOP24's targets file, else every image of the split."""
        path = self.root / DETECTION_TARGETS_FILE
        if not path.exists():
            return np.unique(self._every_truth()[:, :2], axis=0)
        doc = read_json(path)
        if not isinstance(doc, list):
            raise PoseError(str(path), "must be a list of targets")
        rows: dict[tuple[int, int], None] = {}
        for i, t in enumerate(doc):
            try:
                rows[(int(t["scene_id"]), int(t["im_id"]))] = None
            except (TypeError, KeyError, ValueError):
                raise PoseError(f"{path}: target {i}", "needs scene_id and im_id") from None
        scenes = {s: k for k, s in enumerate(dict.fromkeys(s for s, _ in rows))}  # the toolkit groups
        ordered = sorted(rows, key=lambda row: scenes[row[0]])  # images by scene, in order
        return np.array(ordered, dtype=np.int64).reshape(-1, 2)

    def _every_truth(self) -> NDArray[np.int64]:
        rows = []
        for folder in sorted(p for p in self.split_dir.iterdir() if p.is_dir() and p.name.isdigit()):
            scene = int(folder.name)
            for image, records in sorted(self._scene_gt(scene).items()):
                ids, counts = np.unique([_entry(r, "obj_id", "scene_gt") for r in records], return_counts=True)
                rows += [[scene, image, int(o), int(c)] for o, c in zip(ids, counts, strict=True)]
        return np.array(rows, dtype=np.int64).reshape(-1, 4)

    def files(self, scene: int) -> SceneFiles:
        """Which files describe ``scene`` (:mod:`.sensors`)."""
        return scene_files(self.root.name, self.split, scene)

    def scene_path(self, scene: int, stem: str) -> Path:
        """A scene's file of ``stem`` (``"scene_gt"``, ``"scene_gt_info"``, ``"scene_camera"``)."""
        return self.split_dir / f"{scene:06d}" / self.files(scene).name(stem)

    def _scene_gt(self, scene: int) -> dict[int, Any]:
        return read_id_map(self.scene_path(scene, "scene_gt"), "image")

    def scene(self, scene: int) -> dict[int, ImageTruth]:
        """Every image of a scene that its three files describe."""
        gt_path, info_path, camera_path = (self.scene_path(scene, n)
                                           for n in ("scene_gt", "scene_gt_info", "scene_camera"))
        gt, info, camera = (read_id_map(p, "image") for p in (gt_path, info_path, camera_path))
        width = self.files(scene).width or self.image_width
        images = {}
        for image, records in gt.items():
            where = f"{gt_path}: image {image}"
            if not isinstance(records, list):
                raise PoseError(where, "must be a list of records")
            visib = _entry(info, image, str(info_path))
            if not isinstance(visib, list) or len(visib) != len(records):
                raise PoseError(f"{info_path}: image {image}", f"needs one entry per ground truth ({len(records)})")
            cam = _entry(camera, image, str(camera_path))
            if isinstance(cam, dict) and "cam_K" not in cam and "cam_model" in cam:
                raise PoseError(f"{camera_path}: image {image}", "has a camera model (cam_model, HOT3D's fisheye) and "
                                "no cam_K: pimech projects pinhole cameras only")
            k = _matrix(_entry(cam, "cam_K", f"{camera_path}: image {image}"), (3, 3),
                        f"{camera_path}: image {image}: cam_K")
            scale = cam.get("depth_scale", 1.0) if isinstance(cam, dict) else 1.0
            images[image] = ImageTruth(
                np.array([int(_entry(r, "obj_id", where)) for r in records], dtype=np.int64),
                _matrix([_entry(r, "cam_R_m2c", where) for r in records], (-1, 3, 3), f"{where}: cam_R_m2c"),
                _matrix([_entry(r, "cam_t_m2c", where) for r in records], (-1, 3), f"{where}: cam_t_m2c"),
                _matrix([_entry(v, "visib_fract", str(info_path)) for v in visib], (-1,),
                        f"{info_path}: image {image}: visib_fract"),
                k, float(_matrix(scale, (1,), f"{camera_path}: image {image}: depth_scale")[0]), width)
        return images

    def image_truth(self, images: dict[int, ImageTruth], scene: int, image: int) -> ImageTruth:
        """The ground truths of ``image`` among ``images`` (:meth:`scene`), which the targets name."""
        if image not in images:
            raise PoseError(str(self.scene_path(scene, "scene_gt")), f"has no image {image}, which the targets name")
        return images[image]

    def depth_path(self, scene: int, image: int) -> Path:
        """The test image's depth (BOP: ``depth/NNNNNN.png``, or ``.tif``; its sensor's folder in a
        dataset of several)."""
        folder = self.split_dir / f"{scene:06d}" / self.files(scene).depth
        png = folder / f"{image:06d}.png"
        return png if png.exists() or not (folder / f"{image:06d}.tif").exists() else folder / f"{image:06d}.tif"
