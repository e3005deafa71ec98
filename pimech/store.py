"""Reports in the report cache (:mod:`pimech.cache`): one place for the keys,
the serialisation, the shared source name and the write order.

Keys (the same in SQLite and in Redis, where the backend adds
``pimech:report:``):

``<object id>``
    the report, compact JSON, its ``source`` :data:`SHARED_SOURCE`;
``preview-<object id>``
    its preview (:mod:`pimech.preview`), binary PLY;
``points-<object id>``
    its vertices in the model frame, float64 NPY (N, 3): what the service's pose errors
    (MSSD, MSPD) are measured on, stored up to :data:`MAX_ERROR_POINTS` of them;
``alias-<40 hex>``
    the object id of a model file's content analysed with given options
    (:func:`alias_key`), so a batch job skips a file without parsing it.

The preview and the points are written first and the report last: a report
found in the cache always has its preview (and its points, where not too
many). The CLI, the batch jobs and the service all write through
:func:`put`, and by default share one cache file
(:func:`pimech.cache.default_cache_url`).
"""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .geometry import Geometry
from .options import AnalysisOptions
from .preview import preview
from .thresholds import ALGORITHM_VERSION

#: The ``source`` of a report written to a shared cache: client names are never shared.
SHARED_SOURCE = "<upload>"
PREVIEW_PREFIX = "preview-"
POINTS_PREFIX = "points-"
#: Vertices stored for the pose errors at most (24 MB): the errors take the max over every
#: vertex, so a larger model's are not stored (a BOP ``models_eval`` model has tens of thousands).
MAX_ERROR_POINTS = 1 << 20
ALIAS_PREFIX = "alias-"


def preview_key(object_id: str) -> str:
    return PREVIEW_PREFIX + object_id


def points_key(object_id: str) -> str:
    return POINTS_PREFIX + object_id


def points_npy(vertices: NDArray[np.float64]) -> bytes | None:
    """The stored points of an object's ``vertices`` (N, 3), or ``None`` past :data:`MAX_ERROR_POINTS`."""
    if len(vertices) > MAX_ERROR_POINTS:
        return None
    out = io.BytesIO()
    np.save(out, np.ascontiguousarray(vertices, dtype=np.float64), allow_pickle=False)
    return out.getvalue()


def alias_key(data: bytes, fmt: str, options: AnalysisOptions, assets: Mapping[str, bytes] | None = None) -> str:
    """The key that maps a file's content, format and options — and the content of the files it
    refers to (its MTL, its textures: ``assets``, by name) — to its object id."""
    h = hashlib.sha256()
    for part in (ALGORITHM_VERSION, json.dumps(options.key(), sort_keys=True), fmt):
        h.update(part.encode())
        h.update(b"\0")
    h.update(data)
    for name in sorted(assets or {}):
        h.update(b"\0asset\0" + name.encode() + b"\0" + hashlib.sha256((assets or {})[name]).digest())
    return f"{ALIAS_PREFIX}{h.hexdigest()[:40]}"


def report_json(report: Any) -> bytes:
    """A report as the cache stores it: compact JSON, under the shared source name."""
    doc = report.to_dict()
    doc["source"] = SHARED_SOURCE
    return json.dumps(doc, separators=(",", ":")).encode()


@dataclass(frozen=True)
class Stored:
    """What one analysis puts in the cache (made in a worker, written by the driver)."""

    object_id: str
    report: bytes
    preview: bytes
    alias: str | None = None
    points: bytes | None = None

    def writes(self) -> Iterator[tuple[str, bytes]]:
        """``(key, value)`` in the order they must be written: the report last."""
        yield preview_key(self.object_id), self.preview
        if self.points is not None:
            yield points_key(self.object_id), self.points
        yield self.object_id, self.report
        if self.alias is not None:
            yield self.alias, self.object_id.encode()


def stored(geometry: Geometry, report: Any, alias: str | None = None) -> Stored:
    """The cache entries of ``report``, analysed from ``geometry``."""
    return Stored(report.object_id, report_json(report), preview(geometry, report), alias,
                  points_npy(geometry.vertices))


def put(cache: Any, entry: Stored) -> None:
    """Write ``entry`` into ``cache`` (a :class:`~pimech.cache.ReportCache`)."""
    for key, value in entry.writes():
        cache.put(key, value)


def get_report(cache: Any, object_id: str) -> bytes | None:
    return cache.get(object_id)


def get_by_alias(cache: Any, alias: str) -> bytes | None:
    """The report a file's alias points to, or ``None``."""
    oid = cache.get(alias)
    return None if oid is None else cache.get(oid.decode())
