"""Property tests (hypothesis): pose round trips, rigid-motion invariance of the
mass properties, and parsers that answer any bytes with a model or a
``PimechError`` — nothing else, and in bounded time."""

from __future__ import annotations

import io

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import pimech
from pimech.mass import mass_properties
from tests.support import shapes
from tests.support.formats import MESH_FORMATS, write_mesh

quaternions = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1)
vectors = st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=3, max_size=3)

REPORT = pimech.analyze(shapes.moved(shapes.prism(6), *shapes.random_motion(2, shift=300.0)))


@settings(max_examples=80, deadline=None, derandomize=True)
@given(q=quaternions, t=vectors)
def test_pose_round_trip(q, t):
    r = Rotation.from_quat(np.asarray(q) / np.linalg.norm(q)).as_matrix()
    t = np.asarray(t)
    r_pa, t_pa = REPORT.to_principal(r, t)
    r2, t2 = REPORT.to_original(r_pa, t_pa)
    np.testing.assert_allclose(r2, r, atol=1e-12)
    np.testing.assert_allclose(t2, t, atol=1e-9)
    # The same physical pose: every model point lands in the same camera point.
    x = REPORT.model_to_principal_points(np.eye(3) * 10.0 + REPORT.origin)
    np.testing.assert_allclose((REPORT.origin + x @ REPORT.rotation.T) @ r.T + t,
                               x @ r_pa.T + t_pa, atol=1e-8)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(q=quaternions, d=vectors, model=st.sampled_from(["surface", "volume", "vertices"]))
def test_mass_properties_are_invariant_under_rigid_motions(q, d, model):
    v, f = shapes.asymmetric()
    rot = Rotation.from_quat(np.asarray(q) / np.linalg.norm(q)).as_matrix()
    d = np.asarray(d)
    a = mass_properties(pimech.load((v, f)), model)
    b = mass_properties(pimech.load((v @ rot.T + d, f)), model)
    assert b.mass == pytest.approx(a.mass, rel=1e-10)
    np.testing.assert_allclose(b.centroid, rot @ a.centroid + d, atol=1e-9 * (1 + np.abs(d).max()))
    np.testing.assert_allclose(b.tensor, rot @ a.tensor @ rot.T, atol=1e-9 * np.abs(a.tensor).max())


def _valid_files():
    v, f = shapes.asymmetric()
    out = {}
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        for fmt in MESH_FORMATS:
            path = write_mesh(v, f, Path(tmp) / "m", fmt)
            out[fmt] = (path.suffix.lstrip("."), path.read_bytes())
    buf = io.BytesIO()
    np.save(buf, v)
    out["npy"] = ("npy", buf.getvalue())
    out["xyz"] = ("xyz", "\n".join(" ".join(map(str, p)) for p in v).encode())
    out["pcd"] = ("pcd", b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 14\nHEIGHT 1\n"
                         b"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 14\nDATA ascii\n"
                         + "\n".join(" ".join(map(str, p)) for p in v).encode())
    return out


VALID = _valid_files()


@settings(max_examples=400, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(name=st.sampled_from(sorted(VALID)), data=st.data())
@pytest.mark.timeout(120)
def test_parsers_answer_any_bytes(name, data):
    """Mutated and truncated files and random bytes: a Geometry or a PimechError."""
    fmt, valid = VALID[name]
    mode = data.draw(st.sampled_from(["random", "truncate", "flip", "splice"]))
    if mode == "random":
        blob = data.draw(st.binary(max_size=2048))
    elif mode == "truncate":
        blob = valid[: data.draw(st.integers(0, len(valid)))]
    elif mode == "flip":
        arr = bytearray(valid)
        for _ in range(data.draw(st.integers(1, 16))):
            i = data.draw(st.integers(0, len(arr) - 1))
            arr[i] = data.draw(st.integers(0, 255))
        blob = bytes(arr)
    else:
        cut = data.draw(st.integers(0, len(valid)))
        blob = valid[:cut] + data.draw(st.binary(max_size=256)) + valid[cut:]
    try:
        g = pimech.load(blob, format=fmt)
    except pimech.PimechError as exc:
        assert str(exc).startswith("<bytes>: ")
        return
    assert isinstance(g, pimech.Geometry) and np.isfinite(g.vertices).all()
