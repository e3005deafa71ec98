"""``pimech.analyze``: the one entry point (a model in, its :class:`~pimech.report.Report` out),
through the report cache when one is given."""

from __future__ import annotations

import json
import os
from dataclasses import replace
from typing import Any

from . import store
from .appearance import surface_colours
from .cache import open_cache
from .errors import OptionError
from .frame import FrameSelector, principal_frame
from .geometry import Geometry
from .hashing import object_id
from .io import load, load_bytes
from .io.assets import missing
from .mass import evaluation_set, mass_properties
from .measure import diameter
from .options import AnalysisOptions
from .report import Report, by_alias, file_alias
from .symmetry.detect import detect
from .symmetry.known import apply_given


def analyze_geometry(geometry: Geometry, options: AnalysisOptions) -> Report:
    """Analyse loaded geometry with (resolved or not) options."""
    opts = options.resolved(geometry)
    model = opts.inertia
    assert model is not None
    mass = mass_properties(geometry, model)
    points, weights = evaluation_set(geometry, model)
    colour = None
    if opts.symmetry and opts.convention == "appearance" and geometry.appearance is not None:
        areas = None if geometry.faces is None else geometry.face_areas
        colour = surface_colours(geometry.vertices, geometry.faces, areas, geometry.appearance)
    selector = FrameSelector(points, weights, mass.centroid, colour=colour)
    frame = principal_frame(mass.tensor, mass.centroid, selector)
    size_points = geometry.vertices
    size = diameter(size_points)
    group = None
    if opts.symmetry:
        if opts.symmetries is not None:
            group, frame = apply_given(geometry, frame, selector, size, opts.symmetries, opts.tolerance,
                                       opts.detail_area, opts.convention or "geometry")
        else:
            group, frame = detect(geometry, frame, selector, size, opts.tolerance, opts.detail_area,
                                  opts.angle_step_deg, opts.max_fold, opts.convention or "geometry")
    return Report(
        object_id=object_id(geometry, opts.key()),
        kind=geometry.kind,
        inertia=model,
        mass=mass.mass,
        frame=frame,
        diameter=size,
        bbox_min=size_points.min(axis=0),
        bbox_size=size_points.max(axis=0) - size_points.min(axis=0),
        source=geometry.source,
        n_vertices=int(geometry.vertices.shape[0]),
        n_faces=0 if geometry.faces is None else int(geometry.faces.shape[0]),
        normalization=geometry.normalization,
        options=opts,
        symmetry=group,
    )


def analyze(source: Any, inertia: str | None = None, *, format: str | None = None, name: str | None = None,
            options: AnalysisOptions | None = None, cache: Any = None, **option_values: Any) -> Report:
    """Analyse a model: principal frame, symmetry group, BOP symmetries.

    Parameters
    ----------
    source : path, bytes (with ``format``), (n, 3) array, (vertices, faces),
        trimesh / Open3D geometry, or a :class:`~pimech.geometry.Geometry`.
    inertia : {"surface", "volume", "vertices", "points"}, optional
        Mass model; default ``"surface"`` for meshes, ``"points"`` for clouds.
    format : str, optional
        File format of ``source`` when it is bytes.
    name : str, optional
        Name used in messages and as the report's ``source``.
    options : AnalysisOptions, optional
        All options at once; or give them as keywords (``symmetry=False``,
        ``tolerance=0.02``, ``detail_area=0.15``, ``angle_step_deg=5``,
        ``max_fold=24``, ``symmetries=<BOP entry>``): see
        :class:`~pimech.options.AnalysisOptions`.
    cache : ReportCache or str, optional
        A report cache (or its URL, see :func:`pimech.cache.open_cache`): a
        report found there by object id is returned, a new one is stored
        (the cache the service and batch jobs share).

    Returns
    -------
    Report
    """
    if options is None:
        options = AnalysisOptions.from_kwargs(inertia=inertia, **option_values)
    elif inertia is not None or option_values:
        raise OptionError("options", "give either an AnalysisOptions or keyword options, not both")
    if cache is None:
        return analyze_geometry(load(source, format=format, name=name), options)
    reports = open_cache(cache) if isinstance(cache, str) else cache
    if isinstance(source, (str, os.PathLike)) and format is None:
        data, fmt, alias, assets = file_alias(source, options)
        found = by_alias(reports, alias, name or str(source))  # by the file's content: no parsing
        if found is not None:
            for problem in missing(data, fmt, assets)[:1]:  # as the analysis said when it was made
                options.colour_missing(name or str(source), problem)
            return found
        return _through_cache(load_bytes(data, fmt, name or str(source), assets), options, reports, alias)
    return _through_cache(load(source, format=format, name=name), options, reports)


def _through_cache(geometry: Geometry, options: AnalysisOptions, reports: Any, alias: str | None = None) -> Report:
    opts = options.resolved(geometry)
    oid = object_id(geometry, opts.key())
    body = store.get_report(reports, oid)
    if body is not None:
        if alias is not None:  # found by its geometry: next time by its file
            reports.put(alias, oid.encode())
        return replace(Report.from_dict(json.loads(body)), source=geometry.source)
    report = analyze_geometry(geometry, opts)
    store.put(reports, store.stored(geometry, report, alias))
    return report
