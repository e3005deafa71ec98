"""A BOP test split with known symmetries, results files made from its ground truths, and
bop_toolkit's own symmetry samples and pose errors (``tests.support.toolkit``), to compare with."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import open3d as o3d
from PIL import Image
from scipy.spatial.transform import Rotation

from tests.support import shapes, toolkit
from tests.support.formats import write_mesh

WIDTH, HEIGHT = 640, 480
#: Depth PNGs hold tenths of a millimetre, as BOP's do for some datasets.
DEPTH_SCALE = 0.1
K = [[572.4, 0.0, 325.3], [0.0, 573.6, 242.0], [0.0, 0.0, 1.0]]


def _half_turn(axis: int, centre: np.ndarray) -> list[float]:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(np.pi * np.eye(3)[axis]).as_matrix()
    m[:3, 3] = centre - m[:3, :3] @ centre
    return m.reshape(-1).tolist()


def models() -> dict[int, tuple[np.ndarray, np.ndarray, dict]]:
    """obj_id -> (vertices, faces, models_info entry): a box (D2, three half-turns), a
    cylinder (D_inf: an axis and a half-turn), a generic polytope (no symmetry); all in mm,
    away from the file origin."""
    out = {}
    for obj, (make, scale) in {1: (lambda: shapes.box(1.0, 2.0, 3.0), 20.0),
                               2: (lambda: shapes.cylinder(0.5, 2.0), 25.0),
                               3: (lambda: shapes.asymmetric(), 15.0)}.items():
        v, f = make()
        centre = np.array([3.0, -2.0, 5.0]) * obj
        v = v * scale + centre
        diameter = float(np.max(np.linalg.norm(v[:, None] - v[None], axis=2)))
        entry: dict = {"diameter": diameter}
        if obj == 1:
            entry["symmetries_discrete"] = [_half_turn(a, centre) for a in range(3)]
        if obj == 2:
            entry["symmetries_continuous"] = [{"axis": [0, 0, 1], "offset": centre.tolist()}]
            entry["symmetries_discrete"] = [_half_turn(0, centre)]
        out[obj] = (v, f, entry)
    return out


def write_depth(path: Path, placed: list) -> None:
    """The depth image (z, in DEPTH_SCALE units) of every model placed in the image, occluding
    each other: one ray per pixel centre of the one scene they make in the camera frame."""
    scene = o3d.t.geometry.RaycastingScene()
    for v, f, r, t in placed:
        scene.add_triangles(o3d.core.Tensor((v @ r.T + t).astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    k = np.array(K)
    u, v = np.meshgrid(np.arange(WIDTH, dtype=np.float64), np.arange(HEIGHT, dtype=np.float64))
    rays = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], -1)
    rays /= np.linalg.norm(rays, axis=2, keepdims=True)
    cast = np.concatenate([np.zeros_like(rays), rays], axis=2).reshape(-1, 6).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(cast))["t_hit"].numpy().reshape(HEIGHT, WIDTH)
    z = np.where(np.isfinite(hit), hit * rays[..., 2], 0.0)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.round(z / DEPTH_SCALE).astype(np.uint16)).save(path)


def write_eval_dataset(root: Path, scenes: int = 2, images: int = 5, seed: int = 0,
                       targets: bool = True, depth: bool = True, first_scene: int = 0, sensor: str | None = None,
                       number: dict[int, int] | None = None) -> dict:
    """The dataset (its scenes numbered from ``first_scene``); returns its ground truths
    {(scene, image): [(obj, R, t, visib)]}. With ``sensor``, in BOP 2024's layout of several sensors:
    that sensor's scene files (``scene_gt_{sensor}.json`` ...) and depth (``depth_{sensor}/``), and
    no ``camera.json`` (the width is the toolkit's table's). ``number`` renumbers objects (1-3) as a
    dataset whose toolkit tables name other ids."""
    rng = np.random.default_rng(seed)
    found = {(number or {}).get(o, o): m for o, m in models().items()}
    (root / "models").mkdir(parents=True)
    for obj, (v, f, _) in found.items():
        write_mesh(v, f, root / "models" / f"obj_{obj:06d}", "ply")
    (root / "models" / "models_info.json").write_text(json.dumps({str(o): e for o, (_, _, e) in found.items()}))
    if sensor is None:
        (root / "camera.json").write_text(json.dumps({"width": WIDTH, "height": 480}))
    suffix = "" if sensor is None else f"_{sensor}"
    truths, target_rows = {}, []
    for s in range(first_scene, first_scene + scenes):
        folder = root / "test" / f"{s:06d}"
        folder.mkdir(parents=True)
        gt, info, cam = {}, {}, {}
        for i in range(images):
            objs = [1, 2, 3, 1] if i % 2 == 0 else [2, 3, 2]  # two instances of an object in each image
            objs = [(number or {}).get(o, o) for o in objs]
            recs, vis = [], []
            for k, obj in enumerate(objs):
                r = Rotation.random(random_state=rng).as_matrix()
                t = np.array([(k - 1.5) * 90.0, rng.normal() * 30, 700 + 40 * k])
                visib = 0.05 if (i == 1 and k == 0) else float(rng.uniform(0.2, 1.0))  # one barely seen
                recs.append({"cam_R_m2c": r.reshape(-1).tolist(), "cam_t_m2c": t.tolist(), "obj_id": obj})
                vis.append({"visib_fract": visib, "px_count_visib": 100})
            gt[str(i)], info[str(i)] = recs, vis
            cam[str(i)] = {"cam_K": np.array(K).reshape(-1).tolist(), "depth_scale": DEPTH_SCALE}
            truths[(s, i)] = [(o, np.array(r["cam_R_m2c"]).reshape(3, 3), np.array(r["cam_t_m2c"]), v["visib_fract"])
                              for o, r, v in zip(objs, recs, vis, strict=True)]
            if depth:
                write_depth(folder / f"depth{suffix}" / f"{i:06d}.png", [(found[o][0], found[o][1], r, t)
                                                                for o, r, t, _ in truths[(s, i)]])
            for obj in sorted(set(objs)):  # BOP19's targets count the instances at least 0.1 visible
                seen = sum(o == obj and v["visib_fract"] >= 0.1 for o, v in zip(objs, vis, strict=True))
                if seen:
                    target_rows.append({"im_id": i, "inst_count": seen, "obj_id": obj, "scene_id": s})
        for name, doc in (("scene_gt", gt), ("scene_gt_info", info), ("scene_camera", cam)):
            (folder / f"{name}{suffix}.json").write_text(json.dumps(doc))
    if targets:
        (root / "test_targets_bop19.json").write_text(json.dumps(target_rows))
    return truths


def write_results(path: Path, rows: list[tuple[int, int, int, float, np.ndarray, np.ndarray, float]]) -> Path:
    lines = ["scene_id,im_id,obj_id,score,R,t,time"]
    for s, i, o, score, r, t, time in rows:
        lines.append(f"{s},{i},{o},{score!r},{' '.join(repr(float(x)) for x in np.ravel(r))},"
                     f"{' '.join(repr(float(x)) for x in np.ravel(t))},{time!r}")
    path.write_text("\n".join(lines) + "\n")
    return path


def toolkit_symmetries(info: dict, step: float) -> list[dict]:
    """The toolkit's own ``misc.get_symmetry_transformations(info, max_sym_disc_step=step)``."""
    return toolkit.misc.get_symmetry_transformations(info, step)


def toolkit_error(name: str, r: np.ndarray, t: np.ndarray, r_gt: np.ndarray, t_gt: np.ndarray, pts: np.ndarray,
                  syms: list[dict], camera: np.ndarray | None = None) -> float:
    """The toolkit's own ``pose_error.mssd`` or ``pose_error.mspd`` of one pair over ``syms``."""
    t, t_gt = np.reshape(t, (3, 1)), np.reshape(t_gt, (3, 1))
    if name == "mssd":
        return float(toolkit.pose_error.mssd(r, t, r_gt, t_gt, pts, syms))
    return float(toolkit.pose_error.mspd(r, t, r_gt, t_gt, np.asarray(camera), pts, syms))
