"""The report page: what was decided about an object, drawn.

One template (``page.html``) and one script (``page.js``), filled from a
report and a *preview* — the model decimated to at most
:data:`~pimech.preview.PREVIEW_FACES` triangles (quadric edge collapse) or
:data:`~pimech.preview.PREVIEW_POINTS` points, in the PA frame, as binary PLY. The service
serves the page with its scripts from its own ``/static`` (Plotly's bundle
comes from the ``plotly`` package: nothing is fetched from a CDN);
:func:`write_html` writes the same page as one self-contained file.
"""

from __future__ import annotations

import base64
import html
import importlib.util
import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..bop import model_info
from ..errors import PimechError
from ..files import write_atomic
from ..geometry import Geometry
from ..io import load
from ..preview import preview
from ..symmetry.groups import element_axes

#: Colours of the PA axes x, y, z and of symmetry axes (discrete, continuous).
AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")
SYMMETRY_COLOURS = {"discrete": "#ff7f0e", "continuous": "#9467bd"}


def symmetry_axes(report: Any) -> list[dict[str, Any]]:
    """Every axis of the group (PA frame, through the origin) with its order: N or ``∞``."""
    sym = report.symmetry
    if sym is None:
        return []
    lines = element_axes(sym.discrete)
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
    """Plotly's bundle, as the ``plotly`` package ships it: found, not imported (none of
    Plotly's Python runs, so an install may keep the bundle alone: docker/prune.py)."""
    spec = importlib.util.find_spec("plotly")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("plotly is not installed: its bundle draws the report page")
    return Path(spec.submodule_search_locations[0]) / "package_data" / "plotly.min.js"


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
