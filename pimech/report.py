"""``pimech.analyze``: the one entry point, and the report it returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import poses
from .errors import OptionError
from .frame import Frame, FrameSelector, principal_frame
from .geometry import Geometry
from .hashing import ALGORITHM_VERSION, object_id
from .inertia import check_model, default_model, evaluation_set, mass_properties
from .io import load
from .measure import diameter
from .symmetry import detect
from .tolerance import tol


@dataclass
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
    diameter : float
    bbox_min, bbox_size : (3,) float
        Axis-aligned box of the model (model frame), as BOP's models_info.
    symmetry : SymmetryGroup or None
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
    dropped_faces: int
    options: dict[str, Any] = field(default_factory=dict)
    symmetry: Any = None

    @property
    def centroid(self) -> NDArray[np.float64]:
        return self.frame.centroid

    @property
    def rotation(self) -> NDArray[np.float64]:
        """``V``: columns are the principal axes in the model frame."""
        return self.frame.rotation

    def to_principal(self, rotation: ArrayLike, translation: ArrayLike
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Model-frame poses ``(..., 3, 3), (..., 3)`` into the PA frame."""
        return poses.to_principal(rotation, translation, self.rotation, self.centroid)

    def to_original(self, rotation_pa: ArrayLike, translation_pa: ArrayLike
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """PA-frame poses back into the model frame."""
        return poses.to_original(rotation_pa, translation_pa, self.rotation, self.centroid)

    def canonicalize(self, rotation_pa: ArrayLike, reference: ArrayLike | None = None,
                     return_symmetry: bool = False) -> Any:
        """Canonical PA-frame rotations (SPEC.md §1), ``(..., 3, 3)`` in and out.

        With ``return_symmetry=True`` returns a :class:`~pimech.canonical.Canonical`
        holding, per pose, the index into ``symmetry.discrete`` and the angle
        about the continuous axis that were applied.
        """
        from .canonical import canonicalize

        sym = self._require_symmetry()
        result = canonicalize(rotation_pa, sym.discrete, sym.continuous_axes, reference)
        return result if return_symmetry else result.rotation

    def canonicalize_labels(self, rotation: ArrayLike, translation: ArrayLike,
                            frame: str = "principal", reference: ArrayLike | None = None
                            ) -> tuple[NDArray[np.float64], NDArray[np.float64], list[dict[str, Any]]]:
        """Model-frame labels to canonical labels in the PA frame (or model frame).

        Returns rotations, translations and, per pose, the applied symmetry
        (``{"sym_index": k, "sym_angle_deg": θ}``).
        """
        from .canonical import canonicalize

        r_pa, t_pa = self.to_principal(rotation, translation)  # validates the rotations
        sym = self._require_symmetry()
        result = canonicalize(r_pa, sym.discrete, sym.continuous_axes, reference, validate=False)
        extra = [{"sym_index": int(i), "sym_angle_deg": float(np.degrees(a))}
                 for i, a in zip(result.index.reshape(-1), result.angle.reshape(-1), strict=True)]
        if frame == "principal":
            return result.rotation, t_pa, extra
        if frame != "model":
            raise OptionError("frame", f"must be 'principal' or 'model', got {frame!r}")
        r, t = self.to_original(result.rotation, t_pa)
        return r, t, extra

    def _require_symmetry(self) -> Any:
        if self.symmetry is None:
            raise OptionError("symmetry", "this report was made without symmetry detection")
        return self.symmetry

    def model_to_principal_points(self, points: ArrayLike) -> NDArray[np.float64]:
        """Model-frame points ``(n, 3)`` in PA coordinates: ``x_pa = Vᵀ (x − c)``."""
        return (np.asarray(points, dtype=np.float64) - self.centroid) @ self.rotation

    def to_dict(self) -> dict[str, Any]:
        """The JSON report of SPEC.md §4."""
        f = self.frame
        out: dict[str, Any] = {
            "object_id": self.object_id,
            "algorithm_version": ALGORITHM_VERSION,
            "source": self.source,
            "kind": self.kind,
            "inertia": self.inertia,
            "mass": self.mass,
            "centroid": f.centroid.tolist(),
            "principal_moments": f.moments.tolist(),
            "eigen_gaps": f.eigen_gaps.tolist(),
            "degeneracy": f.degeneracy,
            "rotation": f.rotation.tolist(),
            "diameter": self.diameter,
            "bbox_min": self.bbox_min.tolist(),
            "bbox_size": self.bbox_size.tolist(),
            "n_vertices": self.n_vertices,
            "n_faces": self.n_faces,
            "dropped_faces": self.dropped_faces,
            "options": self.options,
        }
        if self.symmetry is not None:
            out["symmetry"] = self.symmetry.to_dict()
            out["bop"] = self.symmetry.bop(self.rotation, self.centroid)
        return out


def analysis_options(geometry: Geometry, inertia: str | None = None, symmetry: bool = True,
                     tolerance: float | None = None, angle_step_deg: float = 5.0,
                     max_fold: int = 24) -> dict[str, Any]:
    """Validated, normalised analysis options (they are part of the object id)."""
    model = inertia or default_model(geometry)
    check_model(geometry, model)
    options: dict[str, Any] = {"inertia": model, "symmetry": bool(symmetry)}
    if symmetry:
        tolerance = tol.symmetry if tolerance is None else float(tolerance)
        if not 0.0 < tolerance < 0.5:
            raise OptionError("tolerance", f"must be in (0, 0.5) diameters, got {tolerance}")
        if not 0.1 <= angle_step_deg <= 90.0:
            raise OptionError("angle_step_deg", f"must be in [0.1, 90], got {angle_step_deg}")
        if not 2 <= max_fold <= 120:
            raise OptionError("max_fold", f"must be in [2, 120], got {max_fold}")
        options.update(tolerance=tolerance, angle_step_deg=float(angle_step_deg), max_fold=int(max_fold))
    return options


def analyze(source: Any, inertia: str | None = None, *, format: str | None = None,
            name: str | None = None, symmetry: bool = True, tolerance: float | None = None,
            angle_step_deg: float = 5.0, max_fold: int = 24) -> Report:
    """Analyse a model: principal frame, symmetry group, BOP symmetries.

    Parameters
    ----------
    source : path, bytes (with ``format``), (n, 3) array, (vertices, faces),
        trimesh / Open3D geometry, or a :class:`~pimech.geometry.Geometry`.
    inertia : {"surface", "volume", "vertices", "points"}, optional
        Mass model; default ``"surface"`` for meshes, ``"points"`` for clouds.
    format : str, optional
        File format of ``source`` when it is bytes.
    symmetry : bool
        Detect the rotational symmetry group (default True).
    tolerance : float, optional
        Symmetry tolerance in units of the diameter (default ``tol.symmetry``).
    angle_step_deg : float
        Grid step of the per-axis angle profile (the paper's 5°).
    max_fold : int
        Largest N tested exactly as 360°/N.

    Returns
    -------
    Report
    """
    geometry: Geometry = load(source, format=format, name=name)
    options = analysis_options(geometry, inertia, symmetry, tolerance, angle_step_deg, max_fold)
    model = options["inertia"]
    mass = mass_properties(geometry, model)
    points, weights = evaluation_set(geometry, model)
    selector = FrameSelector(points, weights, mass.centroid)
    frame = principal_frame(mass.inertia, mass.centroid, selector)
    size_points = geometry.vertices
    size = diameter(size_points)
    group = None
    if symmetry:
        group, frame = detect(geometry, frame, selector, size, options["tolerance"],
                              options["angle_step_deg"], options["max_fold"])
    report = Report(
        object_id=object_id(geometry, options),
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
        dropped_faces=geometry.dropped_faces,
        options=options,
        symmetry=group,
    )
    return report
