"""What the analysis workers run (module-level functions, so they pickle by name).

Everything that costs time in proportion to the upload runs here, inside
the bounded worker pool and its time budget: JSON point lists are parsed,
files are parsed, validated and normalised, the object id is hashed, and
the analysis itself runs. No HTTP here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pimech.errors import GeometryError, PimechError, TooLarge
from pimech.geometry import Geometry
from pimech.options import AnalysisOptions


class MalformedBody(PimechError):
    """The request body is not what its media type says (HTTP 400)."""


class TooManyPoses(TooLarge):
    """A pose batch over the limit, found before it is materialised (HTTP 413)."""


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


def analyze(geometry: Geometry, options: AnalysisOptions) -> tuple[bytes, bytes]:
    """The report JSON (compact) and its preview (the page's decimated geometry)."""
    import orjson

    from pimech.report import analyze_geometry
    from pimech.view import preview

    report = analyze_geometry(geometry, options)
    return orjson.dumps(report.to_dict(), option=orjson.OPT_SERIALIZE_NUMPY), preview(geometry, report)


# ------------------------------------------------------------------------ poses
JSON, NPY, ARROW = "application/json", "application/x-npy", "application/vnd.apache.arrow.stream"


def _pose_json(body: bytes) -> Any:
    import orjson

    try:
        return orjson.loads(body)
    except orjson.JSONDecodeError:
        import json

        try:  # orjson refuses NaN/Infinity and nesting past 1024; the stdlib reads NaN, validation names it
            return json.loads(body)
        except RecursionError:
            raise MalformedBody("poses", "the body is nested too deeply") from None
        except (ValueError, UnicodeDecodeError):
            raise MalformedBody("poses", "body is not valid JSON") from None


def _too_many(count: int | str, limit: int) -> TooManyPoses:
    return TooManyPoses("poses", f"{count} poses exceed the limit of {limit}", limit)


def _npy_poses(body: bytes, report: Any, operation: str, frame: str, limit: int) -> tuple[bytes, str, int]:
    import io

    import numpy as np

    from pimech.errors import PoseError
    from pimech.io.clouds import npy_header
    from pimech.labels import convert

    try:
        shape, dtype, _ = npy_header(body, "poses")
    except GeometryError:
        raise MalformedBody("poses", "body is not a valid .npy array") from None
    if len(shape) != 2 or shape[1] != 12 or dtype.kind != "f":
        raise PoseError("poses", f"NPY poses must be float (N, 12) rows [R row-major, t], got {dtype} {shape}")
    if shape[0] > limit:
        raise _too_many(shape[0], limit)
    arr = np.load(io.BytesIO(body), allow_pickle=False).astype(np.float64, copy=False)
    out = convert(report, operation, arr[:, :9].reshape(-1, 3, 3), arr[:, 9:], frame=frame)
    buf = io.BytesIO()
    np.save(buf, out.table())
    return buf.getvalue(), NPY, len(arr)


def _arrow_poses(body: bytes, report: Any, operation: str, frame: str, limit: int, max_bytes: int | None
                 ) -> tuple[bytes, str, int]:
    from pimech import arrow
    from pimech.errors import PoseError
    from pimech.labels import convert

    try:
        table = arrow.read_stream(body, limit, max_bytes=max_bytes)
    except TooLarge as exc:
        raise (_too_many(f"more than {limit}", limit) if exc.limit == limit else exc) from None
    except PoseError as exc:
        raise MalformedBody(exc.where, exc.what) from None
    rot, tra = arrow.poses_of(table)
    out = convert(report, operation, rot, tra, frame=frame)
    result = arrow.with_poses(table, out.rotation, out.translation, out.sym_index, out.sym_angle_deg)
    return arrow.write_stream(result), ARROW, table.num_rows


def _json_poses(body: bytes, report: Any, operation: str, frame: str, limit: int) -> tuple[bytes, str, int]:
    import numpy as np
    import orjson

    from pimech.errors import PoseError
    from pimech.labels import convert
    from pimech.posefile import ROTATION_KEY, TRANSLATION_KEY, pose_arrays

    count = body.count(f'"{ROTATION_KEY}"'.encode())
    if count > limit:  # refused before the parse
        raise _too_many(count, limit)
    doc = _pose_json(body)
    if not isinstance(doc, dict) or not isinstance(doc.get("poses"), list):
        raise PoseError("poses", 'body must be {"poses": [{"cam_R_m2c": [9], "cam_t_m2c": [3]}, ...]}')
    records = doc["poses"]
    if len(records) > limit:
        raise _too_many(len(records), limit)
    rot, tra = pose_arrays(records, "poses", check_booleans=b"true" in body or b"false" in body)
    out = convert(report, operation, rot, tra, frame=frame, reference=doc.get("reference"))
    # Rows of C-contiguous arrays: orjson writes them without Python floats.
    r_rows, t_rows = np.ascontiguousarray(out.rotation.reshape(-1, 9)), np.ascontiguousarray(out.translation)
    if out.sym_index is not None and out.sym_angle_deg is not None:
        idx, ang = out.sym_index.reshape(-1).tolist(), out.sym_angle_deg.reshape(-1).tolist()
        converted = [{**rec, ROTATION_KEY: rr, TRANSLATION_KEY: tt, "sym_index": k, "sym_angle_deg": a}
                     for rec, rr, tt, k, a in zip(records, r_rows, t_rows, idx, ang, strict=True)]
    else:
        converted = [{**rec, ROTATION_KEY: rr, TRANSLATION_KEY: tt}
                     for rec, rr, tt in zip(records, r_rows, t_rows, strict=True)]
    return orjson.dumps({"poses": converted}, option=orjson.OPT_SERIALIZE_NUMPY), JSON, len(records)


def convert_poses(kind: str, body: bytes, report: Any, operation: str, frame: str, limit: int,
                  max_bytes: int | None = None) -> tuple[bytes, str, int]:
    """Parse, convert (:func:`pimech.labels.convert`) and serialise one pose body.

    Returns ``(body, media type, poses)``. The count limit is checked before
    anything is materialised: from the NPY header, from the Arrow stream's
    metadata (rows, and ``max_bytes`` decoded), or from a count of the rotation
    keys in a JSON body.
    """
    if kind == NPY:
        return _npy_poses(body, report, operation, frame, limit)
    if kind == ARROW:
        return _arrow_poses(body, report, operation, frame, limit, max_bytes)
    return _json_poses(body, report, operation, frame, limit)
