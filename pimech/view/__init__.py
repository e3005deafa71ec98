"""The report page: what was decided about an object, drawn.

One template (``page.html``) and one script (``page.js``), filled from a
report and a *preview* — the model decimated to at most
:data:`PREVIEW_FACES` triangles (quadric edge collapse) or
:data:`PREVIEW_POINTS` points, in the PA frame, as binary PLY. The service
serves the page with its scripts from its own ``/static`` (Plotly's bundle
comes from the ``plotly`` package: nothing is fetched from a CDN);
:func:`write_html` writes the same page as one self-contained file.
"""

from __future__ import annotations

import base64
import html
import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..bop import model_info
from ..errors import PimechError
from ..files import write_atomic
from ..geometry import Geometry
from ..io import load
from ..normalize import drop_degenerate, drop_duplicates
from ..rotations import rotation_angle, rotation_axis

PREVIEW_FACES = 20_000
PREVIEW_POINTS = 20_000
#: The cache key of an object's preview, beside its report (shared by the CLI and the service).
PREVIEW_KEY = "preview-{object_id}"
#: Colours of the PA axes x, y, z and of symmetry axes (discrete, continuous).
AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")
SYMMETRY_COLOURS = {"discrete": "#ff7f0e", "continuous": "#9467bd"}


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
    what edge collapse cannot reduce (it stalls on that cone at 58k faces).
    """
    import fast_simplification
    import open3d as o3d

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
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(faces))
    # About two triangles per cell of a surface grid: start where the count is
    # about the target, then coarser until it fits (it falls as the cell's square).
    voxel = float(np.sqrt(2 * mesh.get_surface_area() / target))
    for _ in range(passes):
        out = mesh.simplify_vertex_clustering(voxel_size=voxel, contraction=contraction)
        v, f = _clean(np.asarray(out.vertices), np.asarray(out.triangles, dtype=np.int64), extent)
        if len(f) <= target:
            break
        voxel *= 1.05 * float(np.sqrt(len(f) / target))
    return v, f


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


def symmetry_axes(report: Any) -> list[dict[str, Any]]:
    """Every axis of the group (PA frame, through the origin) with its order: N or ``∞``."""
    sym = report.symmetry
    if sym is None:
        return []
    lines: list[tuple[NDArray[np.float64], int]] = []
    for element in sym.discrete[1:]:
        angle = float(rotation_angle(element))
        fold = round(2 * np.pi / max(angle, 1e-9))
        axis = rotation_axis(element)
        for i, (other, f) in enumerate(lines):
            if abs(float(axis @ other)) > 1 - 1e-6:
                lines[i] = (other, max(f, fold))
                break
        else:
            lines.append((axis, fold))
    out = [{"axis": a.tolist(), "order": "∞", "kind": "continuous"} for a in sym.continuous_axes]
    if sym.name != "SO3":
        out += [{"axis": a.tolist(), "order": str(f), "kind": "discrete"} for a, f in lines
                if not any(abs(float(a @ np.asarray(c))) > 1 - 1e-6 for c in sym.continuous_axes)]
    return out


def page_data(report: Any) -> dict[str, Any]:
    """Everything the script draws, from a report."""
    d = report.to_dict()
    sym = d.get("symmetry")
    rule = None if sym is None else sym["rule"]
    return {
        "object_id": report.object_id,
        "review": bool(sym and sym.get("review")),
        "reason": None if sym is None else sym.get("reason"),
        "alternatives": [] if sym is None else [{k: a[k] for k in ("group", "kind", "margin", "reason")}
                                                for a in sym.get("alternatives", [])],
        "report": {k: d[k] for k in ("kind", "inertia", "centroid", "origin", "principal_moments", "diameter",
                                     "n_vertices", "n_faces", "source")},
        "group": None if sym is None else sym["group"],
        "order": None if sym is None else sym["order"],
        "source": None if sym is None else sym["source"],
        "rule": rule,
        "axes_colours": AXIS_COLOURS,
        "symmetry_colours": SYMMETRY_COLOURS,
        "symmetry_axes": symmetry_axes(report),
        "tested": [] if sym is None else [
            {"axis": a["axis"], "point": a["point"], "type": a["type"], "fold": a["fold"], "margin": a["margin"],
             "profile": a["profile"], "decisions": a["decisions"]} for a in sym["axes"] if a.get("profile")],
        "models_info": model_info(report),
        "choices": [] if sym is None else (
            [{"group": sym["group"], "symmetries": d["bop"]}]
            + [{"group": a["group"], "symmetries": a["symmetries"]} for a in sym.get("alternatives", [])]),
    }


def _asset(name: str) -> str:
    return resources.files(__package__).joinpath(name).read_text(encoding="utf-8")


def plotly_js_path() -> Path:
    """Plotly's bundle, as the ``plotly`` package ships it."""
    import plotly

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


def script_text(name: str = "page") -> str:
    """A page's script: the shared helpers, then its own."""
    return _asset("common.js") + _asset(f"{name}.js")


def render(report: Any, preview_ply: bytes | None, *, plotly_src: str | None = None, script_src: str | None = None,
           preview_src: str | None = None, report_href: str | None = None, bop_href: str | None = None,
           upload_href: str | None = None) -> str:
    """The page. With ``*_src`` the scripts and the preview are linked (the service);
    without, they are inlined (a self-contained file). With ``upload_href`` a
    person's choice of group is posted there with the model file, as given symmetries."""
    data = page_data(report)
    data["preview_src"] = preview_src
    data["upload_href"] = upload_href
    if preview_src is None and preview_ply is not None:
        data["preview_base64"] = base64.b64encode(preview_ply).decode()
    report_json = json.dumps(report.to_dict())
    as_data = "data:application/json;base64,"
    data["report_href"] = report_href or as_data + base64.b64encode(report_json.encode()).decode()
    data["bop_href"] = bop_href or as_data + base64.b64encode(json.dumps(data["models_info"]).encode()).decode()

    title = f"{data['group'] or 'report'} · {report.object_id}"
    return fill("page", title, data, plotly_src, script_src)


def fill(name: str, title: str, data: Any, plotly_src: str | None = None, script_src: str | None = None) -> str:
    """Template ``<name>.html`` with its data, Plotly and its script ``<name>.js`` (linked or inlined)."""
    def tag(src: str | None, inline: Any) -> str:
        if src is not None:
            return f'<script src="{html.escape(src)}"></script>'
        return "<script>" + inline().replace("</script", "<\\/script") + "</script>"

    # In a script element only "</" could end it early, and "<!--" could start
    # a comment that swallows the scripts after it: both are escaped.
    payload = json.dumps(data).replace("<", "\\u003c")
    page = _asset(f"{name}.html").replace("{{head}}", _asset("head.html").rstrip("\n"))
    return (page.replace("{{title}}", html.escape(title))
            .replace("{{plotly}}", tag(plotly_src, lambda: plotly_js_path().read_text(encoding="utf-8")))
            .replace("{{script}}", tag(script_src, lambda: script_text(name)))
            .replace("{{data}}", payload))


def write_html(report: Any, path: str | Path, geometry: Geometry | None = None) -> None:
    """Write the page as one self-contained file (scripts and preview inlined)."""
    geometry = geometry if geometry is not None else load(report.source)
    text = render(report, preview(geometry, report))
    try:
        write_atomic(Path(path), text.encode("utf-8"))
    except OSError as exc:
        raise PimechError(str(path), f"cannot write file ({exc.strerror or exc})") from None
