"""A small BOP dataset written on the fly: zoo models in mm, splits of scenes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from tests.support import shapes
from tests.support.formats import write_mesh

#: obj_id -> (shape, group, mm scale), placed away from the file origin as BOP models rarely are centred.
MODELS = {
    1: (lambda: shapes.prism(6), "D6", 40.0),
    2: (lambda: shapes.cylinder(0.5, 2.0), "D_inf", 30.0),
    3: (lambda: shapes.asymmetric(), "C1", 25.0),
    5: (lambda: shapes.cone(), "C_inf", 35.0),
}


def write_models(folder: Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for obj_id, (make, _group, scale) in MODELS.items():
        v, f = make()
        v = v * scale + np.array([3.0, -2.0, 5.0]) * obj_id
        write_mesh(v, f, folder / f"obj_{obj_id:06d}", "ply")
        out[obj_id] = (v, f)
    return out


def scene_records(rng: np.random.Generator, images: int, per_image: int, objects: list[int]) -> dict[str, list]:
    gt: dict[str, list] = {}
    for image in range(images):
        recs = []
        for k in range(per_image):
            obj = int(objects[(image + k) % len(objects)])
            r = Rotation.random(random_state=rng).as_matrix()
            t = rng.normal(size=3) * 100 + [0, 0, 800]
            recs.append({"cam_R_m2c": r.reshape(9).tolist(), "cam_t_m2c": t.tolist(), "obj_id": obj,
                         "note": f"i{image}k{k}"})
        gt[str(image)] = recs
    return gt


def write_dataset(root: Path, splits: dict[str, int] | None = None, images: int = 6, per_image: int = 4,
                  seed: int = 0, unknown: int | None = 9) -> Path:
    """``root/models`` and ``root/<split>/<scene>/scene_gt.json`` (plus a scene_camera.json
    that must not be copied). Records of object ``unknown`` have no model."""
    rng = np.random.default_rng(seed)
    write_models(root / "models")
    objects = list(MODELS) + ([unknown] if unknown is not None else [])
    for split, scenes in (splits or {"train_pbr": 2, "test": 1}).items():
        for s in range(scenes):
            scene = root / split / f"{s:06d}"
            scene.mkdir(parents=True)
            (scene / "scene_gt.json").write_text(json.dumps(scene_records(rng, images, per_image, objects)))
            (scene / "scene_camera.json").write_text("{}")
    return root
