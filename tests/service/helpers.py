from __future__ import annotations

import io

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation


def ply_bytes(v, f) -> bytes:
    return trimesh.Trimesh(v, f, process=False).export(file_type="ply")


def pose_records(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    r = Rotation.random(n, random_state=rng).as_matrix()
    t = rng.normal(size=(n, 3)) * 100
    return [{"cam_R_m2c": r[i].reshape(9).tolist(), "cam_t_m2c": t[i].tolist(), "obj_id": 1}
            for i in range(n)], r, t


def npy_bytes(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(arr))
    return buf.getvalue()
