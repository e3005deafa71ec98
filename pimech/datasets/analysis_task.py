"""The worker task of a model collection: one model file's bytes loaded and analysed.

Its own module, named to the engines (:data:`ANALYZE_BYTES`) rather than
imported by :mod:`pimech.datasets.collection`: the analysis (Open3D, SciPy's
spatial queries, the symmetry search) loads where a model is analysed, so a
run whose models all come from the report cache never loads it.
"""

from __future__ import annotations

from .. import store
from ..analysis import analyze_geometry
from ..io import load_bytes
from ..options import AnalysisOptions


def analyze_bytes(data: bytes, fmt: str, name: str, options: AnalysisOptions, alias: str,
                  assets: dict[str, bytes] | None = None) -> store.Stored:
    """The cache entries of one model file's bytes (and of the files it refers to, by name)."""
    geometry = load_bytes(data, fmt, name, assets)
    return store.stored(geometry, analyze_geometry(geometry, options), alias)
