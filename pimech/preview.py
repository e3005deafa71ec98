"""An object's *preview*: the model in the PA frame, decimated to at most
:data:`PREVIEW_FACES` triangles (quadric edge collapse) or :data:`PREVIEW_POINTS`
points, as binary PLY. It is made with every analysis and stored beside the
report (:mod:`pimech.store`); the report page draws it, the service serves it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._open3d import load_open3d
from .geometry import Geometry
from .normalize import drop_degenerate, drop_duplicates

PREVIEW_FACES = 20_000
PREVIEW_POINTS = 20_000


def preview(geometry: Geometry, report: Any, size: int | None = None) -> bytes:
    """The model in the PA frame, decimated to ``size`` faces or points (default
    :data:`PREVIEW_FACES`, :data:`PREVIEW_POINTS`), as binary little-endian PLY."""
    pa = (geometry.vertices - report.origin) @ report.rotation
    if geometry.faces is None:
        size = size or PREVIEW_POINTS
        step = max(1, pa.shape[0] // size)
        return ply_bytes(pa[::step][:size], None)
    size = size or PREVIEW_FACES
    faces = geometry.faces
    if faces.shape[0] > size:
        pa, faces = _decimate(pa, faces, size)
    return ply_bytes(pa, faces)


def _decimate(vertices: NDArray[np.float64], faces: NDArray[np.int64], size: int = PREVIEW_FACES
              ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """At most ``size`` triangles, faithfully and in bounded time.

    Quadric edge collapse (``fast-simplification``) keeps a CAD part's area
    and mass to 1e-4; vertex clustering alone adds ~10 % of spurious area on
    such parts (thin triangles fold). Open3D's own edge collapse is not used:
    its time depends on the mesh (34 s for a subdivided 65k-face cone, 0.1 s
    for a 25k-face prism), and the preview is made with every analysis.
    Clustering, which is linear, first thins very large meshes and finishes
    what edge collapse cannot reduce (it stalls on that cone at 36–58k faces,
    by version).
    """
    import fast_simplification  # these two load in ~1 s: on first use, not with pimech

    o3d = load_open3d()

    extent = float(np.ptp(vertices, axis=0).max())
    v, f = vertices, faces
    if len(f) > 8 * size:
        # Edge collapse costs ~2 µs per face; averaging cells first is 6x cheaper.
        v, f = _cluster(v, f, 4 * size, extent, o3d.geometry.SimplificationContraction.Average, passes=1)
    v, f = fast_simplification.simplify(v, f.astype(np.int32), target_count=size)
    v, f = _clean(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64), extent)
    if len(f) > size:
        v, f = _cluster(v, f, size, extent, o3d.geometry.SimplificationContraction.Quadric)
    return v, f


def _cluster(vertices: NDArray[np.float64], faces: NDArray[np.int64], target: int, extent: float,
             contraction: Any, passes: int = 10) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Open3D's vertex clustering with cells just large enough for ``target`` faces
    (``passes=1``: about ``target``, from the first estimate of the cell size)."""
    o3d = load_open3d()

    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(faces))

    def clustered(voxel: float) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        out = mesh.simplify_vertex_clustering(voxel_size=voxel, contraction=contraction)
        return _clean(np.asarray(out.vertices), np.asarray(out.triangles, dtype=np.int64), extent)

    # About two triangles per cell of a surface grid to start; the count falls
    # as the cell's square, so each step rescales the cell by sqrt(count/target).
    # Every face under the target is surface folded into a coarser cell: the
    # cell is bracketed (too many faces, few enough) and the bracket halved.
    voxel = float(np.sqrt(2 * mesh.get_surface_area() / target))
    best, fits, fine = None, None, None
    for _ in range(passes):
        v, f = clustered(voxel)
        if len(f) <= target:
            best, fits = (v, f), voxel
            if fine is not None or len(f) > 0.9 * target:
                break
            voxel *= 0.95 * float(np.sqrt(max(len(f), 1) / target))
        else:
            fine = voxel
            if fits is not None:
                break
            voxel *= 1.05 * float(np.sqrt(len(f) / target))
    for _ in range(passes // 2 if best is not None and fine is not None and len(best[1]) < 0.9 * target else 0):
        assert fits is not None and fine is not None
        middle = 0.5 * (fine + fits)
        v, f = clustered(middle)
        if len(f) <= target:
            best, fits = (v, f), middle
        else:
            fine = middle
    return best if best is not None else (v, f)


def _clean(vertices: NDArray[np.float64], faces: NDArray[np.int64],
           extent: float) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """What the loader would drop from the float32 preview, dropped here, so both see the same faces."""
    v = vertices.astype(np.float32).astype(np.float64)
    f = faces[drop_degenerate(v, faces, extent)]
    f = f[drop_duplicates(f)]
    used, inverse = np.unique(f, return_inverse=True)
    return v[used], inverse.reshape(-1, 3).astype(np.int64)


def ply_bytes(vertices: NDArray[np.float64], faces: NDArray[np.int64] | None) -> bytes:
    head = ["ply", "format binary_little_endian 1.0", f"element vertex {len(vertices)}",
            "property float x", "property float y", "property float z"]
    if faces is not None:
        head += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    body = np.ascontiguousarray(vertices, dtype="<f4").tobytes()
    if faces is not None:
        rows = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", 3)])
        rows["n"], rows["i"] = 3, faces
        body += rows.tobytes()
    return ("\n".join(head) + "\nend_header\n").encode() + body


def read_preview(data: bytes) -> tuple[NDArray[np.float64], NDArray[np.int64] | None]:
    """Vertices and faces (``None`` for points) of a preview written by :func:`ply_bytes`."""
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode().splitlines()
    nv = int(next(h for h in header if h.startswith("element vertex")).split()[-1])
    face_lines = [h for h in header if h.startswith("element face")]
    v = np.frombuffer(data, dtype="<f4", count=3 * nv, offset=end).reshape(nv, 3).astype(np.float64)
    if not face_lines:
        return v, None
    nf = int(face_lines[0].split()[-1])
    rows = np.frombuffer(data, dtype=[("n", "u1"), ("i", "<i4", 3)], count=nf, offset=end + 12 * nv)
    return v, rows["i"].astype(np.int64)


def glb_bytes(data: bytes) -> bytes:
    """A preview as binary glTF (for tools that draw their own view)."""
    import trimesh

    v, f = read_preview(data)
    geom = trimesh.PointCloud(v) if f is None else trimesh.Trimesh(v, f, process=False)
    return bytes(trimesh.Scene(geom).export(file_type="glb"))
