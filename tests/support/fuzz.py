"""Fuzz targets: every reader and body as a function of bytes, their seeds, and what a finding is.

A target may raise only what the project promises for bad input: pimech's errors (CLI exit 2,
HTTP 4xx) and the service's problems. Anything else is a *finding*: an ``IndexError`` that would be
``internal error``, a ``MemoryError`` under the fuzzer's memory ceiling (a reader that allocated
beyond what its bytes justify), a ``RecursionError`` that nobody caught. ``python -m benchmarks.fuzz``
runs the targets under atheris; ``tests/test_fuzz.py`` runs every seed and every minimised finding
(``tests/fuzz/<target>/``) through its target.
"""

from __future__ import annotations

import base64
import functools
import io
import json
import struct
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import trimesh
from PIL import Image
from scipy.spatial.transform import Rotation

from pimech.appearance import decode_texture
from pimech.errors import PimechError
from pimech.io import load_bytes
from pimech.io.assets import Assets
from pimech.poseio import POSE_FORMATS, Limits, read_bytes
from pimech_service.api.bodies import _multipart_upload
from pimech_service.api.problems import Problem
from pimech_service.tasks import identify
from tests.support import coloured, shapes
from tests.support.bombs import BOMBS

#: Where each target's regression inputs live: its seeds and its minimised findings.
CORPUS = Path(__file__).resolve().parents[1] / "fuzz"
#: The model targets' pose limits: those of a default service.
POSE_LIMITS = {"poses": 1_000_000, "decoded_bytes": 256 << 20}


@functools.cache
def _assets() -> dict[str, bytes]:
    """The files an OBJ target's model refers to: an MTL and its texture."""
    out = io.BytesIO()
    Image.fromarray((np.arange(48).reshape(4, 4, 3) * 5).astype(np.uint8)).save(out, format="PNG")
    return {"model.mtl": b"newmtl paint\nKd 1 1 1\nmap_Kd texture.png\n", "texture.png": out.getvalue()}


def _model(fmt: str) -> Callable[[bytes], object]:
    def run(data: bytes) -> object:
        return load_bytes(data, fmt, "fuzz", _assets() if fmt == "obj" else None)

    return run


def _texture(data: bytes) -> object:
    if Assets().bounded("fuzz", data):  # the header check every reader makes first
        return decode_texture(data, "fuzz", "fuzz")
    return None


def _poses(name: str) -> Callable[[bytes], object]:
    def run(data: bytes) -> object:
        return read_bytes(data, POSE_FORMATS[name], Limits(**POSE_LIMITS), "fuzz")

    return run


#: The boundary of every multipart body the target builds around its input.
BOUNDARY = "pimechfuzz"


def _multipart(data: bytes) -> object:
    upload = _multipart_upload(f"multipart/form-data; boundary={BOUNDARY}", data, None)
    return identify(upload, {"symmetry": False})


#: Every target by name: a function of the input's bytes.
TARGETS: dict[str, Callable[[bytes], object]] = {
    **{fmt: _model(fmt) for fmt in ("ply", "obj", "off", "stl", "glb", "gltf", "npy", "pcd", "xyz")},
    "texture": _texture,
    **{f"poses-{name}": _poses(name) for name in ("json", "npy", "arrow-stream", "arrow", "parquet")},
    "multipart": _multipart,
}


#: What a target may raise: the errors the project promises for bad input.
EXPECTED: tuple[type[BaseException], ...] = (PimechError, Problem)


def finding(target: str, data: bytes) -> BaseException | None:
    """What ``data`` makes ``target`` raise beyond :data:`EXPECTED`, or ``None``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a warning is an answer, not a finding
        try:
            TARGETS[target](data)
        except EXPECTED:
            return None
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                raise
            return exc
    return None


def signature(exc: BaseException) -> str:
    """A finding's kind: its type and where it was raised (file and line), so that two inputs that
    reach one bug are one finding."""
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    where = "" if tb is None else f" at {Path(tb.tb_frame.f_code.co_filename).name}:{tb.tb_lineno}"
    return f"{type(exc).__name__}{where}"


def minimise(target: str, data: bytes, kind: str, budget: int = 2000) -> bytes:
    """The shortest input found by removing chunks (halving their size) that still raises ``kind``."""
    best, chunk, tries = data, max(1, len(data) // 2), 0
    while chunk >= 1 and tries < budget:
        start, shrunk = 0, False
        while start < len(best) and tries < budget:
            candidate = best[:start] + best[start + chunk:]
            tries += 1
            exc = finding(target, candidate)
            if candidate and exc is not None and signature(exc) == kind:
                best, shrunk = candidate, True
            else:
                start += chunk
        if not shrunk:
            chunk //= 2
    return best


def _seed_models() -> dict[str, list[bytes]]:
    v, f = shapes.asymmetric()
    mesh = trimesh.Trimesh(v, f, process=False)
    cube = coloured.cube_one_face()
    seeds: dict[str, list[bytes]] = {
        "ply": [mesh.export(file_type="ply"), mesh.export(file_type="ply", encoding="ascii"), cube.ply()],
        "obj": [mesh.export(file_type="obj").encode(),
                b"mtllib model.mtl\nusemtl paint\n" + "\n".join(
                    [f"v {x:.6g} {y:.6g} {z:.6g}" for x, y, z in cube.vertices]
                    + [f"vt {u:.3g} {w:.3g}" for u, w in cube.uv()]
                    + [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in cube.faces]).encode()],
        "off": [mesh.export(file_type="off").encode(), cube.off()],
        "stl": [mesh.export(file_type="stl"), mesh.export(file_type="stl_ascii").encode()],
        "glb": [mesh.export(file_type="glb"), cube.glb(), cube.glb(textured=True)],
        "gltf": [json.dumps(_embedded_gltf(cube.glb())).encode()],
        "npy": [_npy(v)],
        "pcd": [_pcd(v)],
        "xyz": ["\n".join(f"{x:.6g} {y:.6g} {z:.6g}" for x, y, z in v).encode()],
    }
    for fmt, data in BOMBS.values():
        seeds[fmt].append(data)
    return seeds


def _npy(points: np.ndarray) -> bytes:
    out = io.BytesIO()
    np.save(out, points)
    return out.getvalue()


def _pcd(points: np.ndarray) -> bytes:
    head = (f"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {len(points)}\nHEIGHT 1\n"
            f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(points)}\nDATA binary\n").encode()
    return head + points.astype("<f4").tobytes()


def _embedded_gltf(glb: bytes) -> dict:
    size = struct.unpack_from("<I", glb, 12)[0]
    doc = json.loads(glb[20: 20 + size])
    blob = glb[20 + size + 8:]
    doc["buffers"] = [{"byteLength": len(blob),
                       "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}]
    return doc


def _seed_poses() -> dict[str, list[bytes]]:
    rng = np.random.default_rng(0)
    r = Rotation.random(5, random_state=rng).as_matrix()
    t = rng.normal(size=(5, 3)) * 100
    records = [{"cam_R_m2c": r[i].ravel().tolist(), "cam_t_m2c": t[i].tolist(), "obj_id": 1} for i in range(5)]
    table = pa.table({"cam_R_m2c": pa.FixedSizeListArray.from_arrays(pa.array(r.reshape(-1)), 9),
                      "cam_t_m2c": pa.FixedSizeListArray.from_arrays(pa.array(t.reshape(-1)), 3),
                      "obj_id": pa.array(np.ones(5, np.int64))})
    streams = {}
    for name, writer in (("arrow-stream", pa.ipc.new_stream), ("arrow", pa.ipc.new_file)):
        sink = io.BytesIO()
        with writer(sink, table.schema) as w:
            w.write_table(table)
        streams[name] = sink.getvalue()
    parquet = io.BytesIO()
    pq.write_table(table, parquet)
    return {"poses-json": [json.dumps(records).encode(), json.dumps({"1": records[:2]}).encode()],
            "poses-npy": [_npy(np.concatenate([r.reshape(5, 9), t], axis=1))],
            "poses-arrow-stream": [streams["arrow-stream"]], "poses-arrow": [streams["arrow"]],
            "poses-parquet": [parquet.getvalue()]}


def _part(headers: str, body: bytes) -> bytes:
    return f"--{BOUNDARY}\r\n{headers}\r\n\r\n".encode() + body + b"\r\n"


def _seed_multipart(models: dict[str, list[bytes]]) -> list[bytes]:
    mtl = b"newmtl paint\nKd 1 1 1\nmap_Kd texture.png\n"
    obj = models["obj"][1]
    texture = _assets()["texture.png"]
    return [
        _part('Content-Disposition: form-data; name="file"; filename="m.ply"', models["ply"][0])
        + f"--{BOUNDARY}--\r\n".encode(),
        _part('Content-Disposition: form-data; name="file"; filename="m.obj"', obj)
        + _part('Content-Disposition: form-data; name="asset"; filename="model.mtl"', mtl)
        + _part('Content-Disposition: form-data; name="asset"; filename="texture.png"', texture)
        + _part('Content-Disposition: form-data; name="symmetries"', b'{"symmetries_discrete": []}')
        + f"--{BOUNDARY}--\r\n".encode(),
    ]


def seeds() -> dict[str, list[bytes]]:
    """A few valid inputs per target (and the known bombs): where fuzzing starts."""
    models = _seed_models()
    out = {**models, **_seed_poses(), "multipart": _seed_multipart(models)}
    out["texture"] = [_encoded(_assets()["texture.png"], kind) for kind in ("PNG", "JPEG", "WEBP")]
    return out


def _encoded(png: bytes, kind: str) -> bytes:
    out = io.BytesIO()
    Image.open(io.BytesIO(png)).save(out, format=kind)
    return out.getvalue()


def write_seeds(directory: Path = CORPUS) -> int:
    """Write :func:`seeds` under ``directory/<target>/seed-<k>``; how many files were written."""
    count = 0
    for target, inputs in seeds().items():
        folder = directory / target
        folder.mkdir(parents=True, exist_ok=True)
        for k, data in enumerate(inputs):
            (folder / f"seed-{k}").write_bytes(data)
            count += 1
    return count
