"""What the analysis workers run (module-level functions, so they pickle by name).

Everything that costs time in proportion to the upload runs here, inside
the bounded worker pool and its time budget: JSON point lists are parsed,
files are parsed, validated and normalised, the object id is hashed, and
the analysis itself runs. No HTTP here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pimech.errors import GeometryError, PimechError
from pimech.geometry import Geometry
from pimech.options import AnalysisOptions


class MalformedBody(PimechError):
    """The request body is not what its media type says (HTTP 400)."""


@dataclass(frozen=True)
class Upload:
    """An upload as received: a model file's bytes, or a JSON body of points."""

    kind: str  # "file" | "points"
    data: bytes
    format: str | None = None
    given: Any = None  # a BOP entry for the symmetries, or None


@dataclass(frozen=True)
class Identified:
    object_id: str
    geometry: Geometry
    options: AnalysisOptions


NAME = "<upload>"  # client-supplied names never reach a shared report


def _json(data: bytes) -> Any:
    import orjson

    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError:
        import json

        try:  # orjson refuses NaN/Infinity and deep nesting; the stdlib names NaN later
            return json.loads(data)
        except RecursionError:
            raise MalformedBody("<points>", "JSON is nested too deeply") from None
        except (ValueError, UnicodeDecodeError):
            raise MalformedBody("<points>", "body is not valid JSON") from None


def _points(data: bytes) -> tuple[Any, Any]:
    doc = _json(data)
    if not isinstance(doc, dict) or "points" not in doc:
        raise GeometryError("<points>", 'JSON upload must be {"points": [[x, y, z], ...]}')
    points = doc["points"]
    if (b"true" in data or b"false" in data) and isinstance(points, list) and any(
            type(x) is bool for p in points if isinstance(p, list) for x in p):
        raise GeometryError("<points>", "coordinates must be real numbers, got booleans")
    return points, doc.get("symmetries")


def identify(upload: Upload, option_values: dict[str, Any]) -> Identified:
    """Parse, validate and normalise the upload; resolve the options; hash the id."""
    from pimech.geometry import make_geometry
    from pimech.hashing import object_id
    from pimech.io import load_bytes

    given = upload.given
    if upload.kind == "points":
        points, in_body = _points(upload.data)
        given = in_body if in_body is not None else given
        geometry = make_geometry(points, None, "<points>")  # never a path, whatever the JSON holds
    else:
        if upload.format is None:
            raise GeometryError(NAME, "cannot tell the model's format; pass ?format=")
        geometry = load_bytes(upload.data, upload.format, NAME)
    values = dict(option_values)
    if given is not None:
        values["symmetries"] = given
    options = AnalysisOptions.from_kwargs(**values).resolved(geometry)
    return Identified(object_id(geometry, options.key()), geometry, options)


def analyze(geometry: Geometry, options: AnalysisOptions) -> bytes:
    """The report JSON (compact)."""
    import orjson

    from pimech.report import analyze_geometry

    report = analyze_geometry(geometry, options)
    return orjson.dumps(report.to_dict(), option=orjson.OPT_SERIALIZE_NUMPY)
