"""What the analysis workers run (module-level functions, so they pickle by name).

Everything that costs time in proportion to the upload runs here, inside
the bounded worker pool and its time budget: JSON point lists are parsed,
files are parsed, validated and normalised, the object id is hashed, and
the analysis itself runs. No HTTP here.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from pimech import poseio, store
from pimech.analysis import analyze_geometry
from pimech.errors import FormatError, GeometryError, PimechWarning
from pimech.geometry import Geometry, make_geometry
from pimech.hashing import object_id
from pimech.io import load_bytes
from pimech.metrics import Symmetries
from pimech.options import AnalysisOptions
from pimech.poseio import Limits
from pimech.poseio.records import parse_json
from pimech.poseio.scored import score_stream
from pimech.process import collection_paused


@dataclass(frozen=True)
class Upload:
    """An upload as received: a model file's bytes, or a JSON body of points."""

    kind: str  # "file" | "points"
    data: bytes
    format: str | None = None
    given: Any = None  # a BOP entry for the symmetries, or None
    assets: dict[str, bytes] | None = None  # the files the model refers to, by name


@dataclass(frozen=True)
class Identified:
    object_id: str
    geometry: Geometry
    options: AnalysisOptions


NAME = store.SHARED_SOURCE  # client-supplied names never reach a shared report


def _points(data: bytes) -> tuple[Any, Any]:
    doc = parse_json(data, "<points>")
    if not isinstance(doc, dict) or "points" not in doc:
        raise GeometryError("<points>", 'JSON upload must be {"points": [[x, y, z], ...]}')
    points = doc["points"]
    if (b"true" in data or b"false" in data) and isinstance(points, list) and any(
            type(x) is bool for p in points if isinstance(p, list) for x in p):
        raise GeometryError("<points>", "coordinates must be real numbers, got booleans")
    try:
        array = np.asarray(points)
    except ValueError:  # ragged: make_geometry names the shape
        return points, doc.get("symmetries")
    if array.size and array.dtype.kind not in "iuf":  # numpy would read "1" as 1 further on
        raise GeometryError("<points>", "coordinates must be real numbers")
    points = array
    return points, doc.get("symmetries")


def identify(upload: Upload, option_values: dict[str, Any]) -> Identified:
    """Parse, validate and normalise the upload; resolve the options; hash the id."""
    given = upload.given
    if upload.kind == "points":
        points, in_body = _points(upload.data)
        given = in_body if in_body is not None else given
        geometry = make_geometry(points, None, "<points>")  # never a path, whatever the JSON holds
    else:
        if upload.format is None:
            raise GeometryError(NAME, "cannot tell the model's format; pass ?format=")
        geometry = load_bytes(upload.data, upload.format, NAME, upload.assets)
    values = dict(option_values)
    if geometry.appearance_problem is not None and values.get("convention") != "geometry":
        # Over HTTP a file the model refers to is sent with it: one left out is an error, not a guess.
        raise GeometryError(NAME, f"{geometry.appearance_problem}: send it as an 'asset' part of a multipart "
                                  "upload, or analyse with convention=geometry")
    if given is not None:
        values["symmetries"] = given
    with warnings.catch_warnings():  # the answer names ignored keys (Pimech-Warning), not the worker's stderr
        warnings.simplefilter("ignore", PimechWarning)
        options = AnalysisOptions.from_kwargs(**values).resolved(geometry)
    return Identified(object_id(geometry, options.key()), geometry, options)


def analyze(geometry: Geometry, options: AnalysisOptions) -> store.Stored:
    """The report's cache entries: its JSON and its preview (:mod:`pimech.store`)."""
    return store.stored(geometry, analyze_geometry(geometry, options))


# ------------------------------------------------------------------------ poses
#: The pose media types the service reads and answers in.
SERVED_TYPES = [m for f in poseio.POSE_FORMATS.values() if f.served for m in f.media_types]


def convert_poses(media_type: str, body: bytes, report: Any, operation: str, frame: str, reference: Any,
                  limits: Limits) -> tuple[bytes | bytearray, str, int]:
    """Parse, convert (:func:`pimech.poseio.convert_table`) and serialise one pose body.

    Returns ``(body, media type, poses)``. The count limit is checked before
    anything is materialised: from the NPY header, from the Arrow stream's
    metadata (rows, and bytes decoded), or from a count of the rotation keys
    in a JSON body.
    """
    fmt = poseio.format_of_media_type(media_type)
    if fmt is None:
        raise FormatError("poses", f"poses must be one of {', '.join(SERVED_TYPES)}")
    with collection_paused():  # a JSON body's records are a tree of containers: nothing to collect
        table = poseio.read_bytes(body, fmt, limits)
        update = poseio.convert_table(table, report, operation, frame=frame, reference=reference)
        return poseio.write_as(table, update, fmt), fmt.media_type, table.size


def pose_errors(body: bytes, points: bytes, symmetries: dict[str, Any],
                limits: Limits) -> tuple[bytes | bytearray, int]:
    """The errors of an Arrow stream of estimates and ground truths (:mod:`pimech.poseio.scored`),
    on an object's stored ``points`` (NPY) and its BOP ``symmetries``; and the row count."""
    vertices = np.load(io.BytesIO(points), allow_pickle=False)
    with collection_paused():
        return score_stream(body, vertices, Symmetries.from_bop(symmetries), limits)
