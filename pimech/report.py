"""The report of an object (:class:`Report`), and finding one in a report cache without
parsing the model again (:func:`lookup`). Making one is :mod:`pimech.analysis`'s."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import store
from .cache import open_cache
from .canonical import canonicalize
from .errors import OptionError
from .frame import Frame
from .io import format_of, gather, read_file
from .labels import NO_SYMMETRY, PoseFrame, convert
from .normalize import Normalization
from .options import AnalysisOptions
from .symmetry.given import GivenSymmetries
from .symmetry.result import SymmetryGroup
from .thresholds import ALGORITHM_VERSION


@dataclass(frozen=True)
class Report:
    """Everything pimech knows about one object.

    Attributes
    ----------
    object_id : str
    kind : str
        ``"mesh"`` or ``"point_cloud"``.
    inertia : str
        The mass model used.
    mass : float
    frame : Frame
        The PA frame: ``x_model = origin + V x_pa``.
    diameter : float
    bbox_min, bbox_size : (3,) float
        Axis-aligned box of the model (model frame), as BOP's models_info.
    source : str
        Where the model came from (a path, ``<upload>``, ``<array>``).
    symmetry : SymmetryGroup or None
    options : AnalysisOptions
    """

    object_id: str
    kind: str
    inertia: str
    mass: float
    frame: Frame
    diameter: float
    bbox_min: NDArray[np.float64]
    bbox_size: NDArray[np.float64]
    source: str
    n_vertices: int
    n_faces: int
    normalization: Normalization
    options: AnalysisOptions
    symmetry: SymmetryGroup | None = None

    @property
    def centroid(self) -> NDArray[np.float64]:
        return self.frame.centroid

    @property
    def origin(self) -> NDArray[np.float64]:
        """The PA frame's origin ``c`` (the centroid, or the symmetry group's fixed point)."""
        return self.frame.centre

    @property
    def rotation(self) -> NDArray[np.float64]:
        """``V``: columns are the PA axes in the model frame."""
        return self.frame.rotation

    @property
    def dropped_faces(self) -> int:
        return self.normalization.degenerate_faces + self.normalization.duplicate_faces

    # ------------------------------------------------------------------ poses
    @property
    def pose_frame(self) -> PoseFrame:
        """What the pose pipeline (:func:`pimech.labels.convert`) needs of this report: the PA
        frame and, with symmetry analysis, the group."""
        sym = self.symmetry
        return PoseFrame(self.rotation, self.origin, None if sym is None else sym.discrete,
                         None if sym is None else sym.continuous_axes)

    def to_principal(self, rotation: ArrayLike, translation: ArrayLike
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Model-frame poses ``(..., 3, 3), (..., 3)`` into the PA frame: ``R V``, ``t + R c``."""
        out = convert(self.pose_frame, "to-principal", rotation, translation)
        return out.rotation, out.translation

    def to_original(self, rotation_pa: ArrayLike, translation_pa: ArrayLike
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """PA-frame poses back into the model frame: ``R_pa Vᵀ``, ``t_pa − R c``."""
        out = convert(self.pose_frame, "to-original", rotation_pa, translation_pa)
        return out.rotation, out.translation

    def canonicalize(self, rotation_pa: ArrayLike, reference: ArrayLike | None = None,
                     return_symmetry: bool = False) -> Any:
        """Canonical PA-frame rotations, ``(..., 3, 3)`` in and out.

        With ``return_symmetry=True`` returns a :class:`~pimech.canonical.Canonical`
        holding, per pose, the index into ``symmetry.discrete`` and the angle
        about the continuous axis that were applied.
        """
        sym = self.require_symmetry()
        result = canonicalize(rotation_pa, sym.discrete, sym.continuous_axes, reference)
        return result if return_symmetry else result.rotation

    def canonicalize_labels(self, rotation: ArrayLike, translation: ArrayLike, frame: str = "principal",
                            reference: ArrayLike | None = None
                            ) -> tuple[NDArray[np.float64], NDArray[np.float64], list[dict[str, Any]]]:
        """Model-frame labels to canonical labels, with the applied symmetry per pose."""
        out = convert(self.pose_frame, "canonicalize", rotation, translation, frame=frame, reference=reference)
        return out.rotation, out.translation, out.symmetry_records()

    def require_symmetry(self) -> SymmetryGroup:
        if self.symmetry is None:
            raise OptionError("symmetry", NO_SYMMETRY)
        return self.symmetry

    def model_to_principal_points(self, points: ArrayLike) -> NDArray[np.float64]:
        """Model-frame points ``(n, 3)`` in PA coordinates: ``x_pa = Vᵀ (x − c)``."""
        return (np.asarray(points, dtype=np.float64) - self.origin) @ self.rotation

    def bop_symmetries(self) -> dict[str, Any]:
        """BOP ``symmetries_discrete`` / ``symmetries_continuous`` (model frame)."""
        return self.require_symmetry().bop(self.rotation, self.origin)

    # ------------------------------------------------------------------- JSON
    def to_dict(self) -> dict[str, Any]:
        """The JSON report (``docs/conventions.md``)."""
        f = self.frame
        out: dict[str, Any] = {
            "object_id": self.object_id,
            "algorithm_version": ALGORITHM_VERSION,
            "source": self.source,
            "kind": self.kind,
            "inertia": self.inertia,
            "mass": self.mass,
            "centroid": f.centroid.tolist(),
            "origin": f.centre.tolist(),
            "principal_moments": f.moments.tolist(),
            "eigen_gaps": f.eigen_gaps.tolist(),
            "degeneracy": f.degeneracy,
            "unique_axis": f.unique_axis,
            "rotation": f.rotation.tolist(),
            "diameter": self.diameter,
            "bbox_min": self.bbox_min.tolist(),
            "bbox_size": self.bbox_size.tolist(),
            "n_vertices": self.n_vertices,
            "n_faces": self.n_faces,
            "dropped_faces": self.dropped_faces,
            "normalization": self.normalization.to_dict(),
            "options": self.options.key(),
        }
        if self.symmetry is not None:
            out["symmetry"] = self.symmetry.to_dict()
            out["bop"] = self.bop_symmetries()
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Report:
        """A report from its JSON (e.g. a cached one); the inverse of :meth:`to_dict`."""
        frame = Frame(np.asarray(d["centroid"], float), np.asarray(d["rotation"], float),
                      np.asarray(d["principal_moments"], float), np.asarray(d["eigen_gaps"], float),
                      d["degeneracy"], d.get("unique_axis"), np.asarray(d.get("origin", d["centroid"]), float))
        opts = dict(d.get("options", {}))
        given = opts.pop("symmetries", None)
        options = AnalysisOptions.from_kwargs(**opts)
        if given is not None:
            options = AnalysisOptions.from_kwargs(**opts, symmetries=GivenSymmetries.from_key(given))
        norm = d.get("normalization", {})
        return cls(
            object_id=d["object_id"], kind=d["kind"], inertia=d["inertia"], mass=float(d["mass"]), frame=frame,
            diameter=float(d["diameter"]), bbox_min=np.asarray(d["bbox_min"], float),
            bbox_size=np.asarray(d["bbox_size"], float), source=d.get("source", ""),
            n_vertices=int(d["n_vertices"]), n_faces=int(d["n_faces"]),
            normalization=Normalization(**norm) if norm else Normalization(), options=options,
            symmetry=None if d.get("symmetry") is None else SymmetryGroup.from_dict(d["symmetry"]),
        )


def file_alias(path: str | os.PathLike[str], options: AnalysisOptions
               ) -> tuple[bytes, str, str, dict[str, bytes]]:
    """A model file's bytes, its format, the key of its alias (:func:`pimech.store.alias_key`) and
    the files it refers to (:func:`pimech.io.assets.gather`)."""
    data, fmt = read_file(path), format_of(str(path))
    assets = gather(data, fmt, os.path.dirname(os.path.abspath(path)))
    return data, fmt, store.alias_key(data, fmt, options, assets), assets


def by_alias(reports: Any, alias: str, source: str) -> Report | None:
    """The report an alias points to, named ``source``; ``None`` on a miss."""
    body = store.get_by_alias(reports, alias)
    return None if body is None else replace(Report.from_dict(json.loads(body)), source=source)


def lookup(source: Any, options: AnalysisOptions, cache: Any) -> Report | None:
    """The cached report of a model file analysed with ``options``, found by the file's content
    without parsing it; ``None`` for other sources or a miss."""
    if cache is None or not isinstance(source, (str, os.PathLike)):
        return None
    reports = open_cache(cache) if isinstance(cache, str) else cache
    return by_alias(reports, file_alias(source, options)[2], str(source))
