"""The analysis options: one frozen, self-validating type.

Each scalar field is declared from :mod:`pimech.option_table`, which holds its
default and presentation (help text, range, choices); the CLI flags
(:mod:`pimech.cli`), the FastAPI query parameters and enums (``service``), the
object id and the JSON report's ``options`` are all built from that one table,
so an option exists in exactly one place.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any

from .errors import GeometryError, OptionError, PimechWarning
from .mass import check_model, default_model
from .option_table import OPTION_FIELDS, OptionSpec, declared
from .symmetry.given import GivenSymmetries

if TYPE_CHECKING:
    from .geometry import Geometry


@dataclass(frozen=True)
class AnalysisOptions:
    """What to compute for a model; part of its object id.

    Attributes
    ----------
    inertia : {"surface", "volume", "vertices", "points"} or None
        Mass model; ``None`` picks ``"surface"`` for meshes, ``"points"`` for clouds.
    symmetry : bool
        Detect the rotational symmetry group.
    tolerance : float
        Symmetry tolerance, a fraction of the diameter: a rotated copy must
        come back within this distance of the surface ...
    detail_area : float
        ... everywhere except on at most this fraction of the surface area
        (the details: a notch, a hole, lettering), and its mean distance must
        stay below half the tolerance.
    angle_step_deg : float
        Step of the per-axis deviation profile (the paper's 5°), degrees.
    max_fold : int
        Largest N tested exactly as 360°/N.
    convention : {"appearance", "geometry"} or None
        Judge symmetry by shape and colour (as a camera sees the model) or
        by shape alone; ``None`` picks ``"appearance"`` for a model that
        carries colour. A model without colour is judged by its shape either
        way, and resolves to ``"geometry"`` (one object id for both).
    symmetries : GivenSymmetries or None
        A symmetry set given by a person (BOP semantics); it replaces
        detection and enters the object id.
    """

    inertia: str | None = declared("inertia")
    symmetry: bool = declared("symmetry")
    tolerance: float = declared("tolerance")
    detail_area: float = declared("detail_area")
    angle_step_deg: float = declared("angle_step_deg")
    max_fold: int = declared("max_fold")
    convention: str | None = declared("convention")
    symmetries: GivenSymmetries | None = field(default=None, compare=True)

    def __post_init__(self) -> None:
        for f, spec in _specs():
            value = getattr(self, f.name)
            if f.type in ("float", float):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise OptionError(f.name, f"must be a number, got {value!r}")
                object.__setattr__(self, f.name, float(value))
            elif f.type in ("int", int):
                if isinstance(value, bool) or (not isinstance(value, int) and not (
                        isinstance(value, float) and value.is_integer())):
                    raise OptionError(f.name, f"must be a whole number, got {value!r}")
                object.__setattr__(self, f.name, int(value))
            elif f.type in ("bool", bool):
                if not isinstance(value, bool):
                    raise OptionError(f.name, f"must be true or false, got {value!r}")
            spec.check(f.name, getattr(self, f.name))
        if self.symmetries is not None and not self.symmetry:
            raise OptionError("symmetries", "given symmetries need symmetry analysis (symmetry: true)")

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> AnalysisOptions:
        """Options from keyword arguments; ``None`` means the default."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - names)
        if unknown:
            raise OptionError(unknown[0], f"unknown analysis option; known: {', '.join(sorted(names))}")
        given = {k: v for k, v in kwargs.items() if v is not None or k == "inertia"}
        if given.get("symmetries") is not None:
            given["symmetries"] = GivenSymmetries.from_entry(given["symmetries"])
        return cls(**given)

    def resolved(self, geometry: Geometry) -> AnalysisOptions:
        """The options with the mass model and the convention chosen and checked for ``geometry``.

        Raises a :class:`~pimech.errors.GeometryError` when the appearance
        convention is asked of a model whose colour could not be read (a
        missing texture); without it, that model is judged by its shape, with a
        :class:`~pimech.errors.PimechWarning` that names the file.
        """
        model = self.inertia or default_model(geometry)
        check_model(geometry, model)
        convention = self._convention(geometry)
        if model == self.inertia and convention == self.convention:
            return self
        return replace(self, inertia=model, convention=convention)

    def _convention(self, geometry: Geometry) -> str:
        if geometry.appearance is None and geometry.appearance_problem is not None:
            self.colour_missing(geometry.source, geometry.appearance_problem)
        return "appearance" if geometry.appearance is not None and self.convention != "geometry" else "geometry"

    def colour_missing(self, source: str, problem: str) -> None:
        """A model's colour could not be read (``problem`` names the file): an error under the appearance
        convention, a :class:`~pimech.errors.PimechWarning` by default, nothing under geometry."""
        if not self.symmetry or self.convention == "geometry":
            return
        if self.convention == "appearance":
            raise GeometryError(source, f"{problem} (needed by convention appearance)")
        warnings.warn(PimechWarning(f"{source}: {problem}; its symmetry is judged by its shape alone"), stacklevel=4)

    def key(self) -> dict[str, Any]:
        """The options that change the result, as plain JSON (hashed into the object id)."""
        out: dict[str, Any] = {}
        for f, spec in _specs():
            if spec.needs_symmetry and not self.symmetry:
                continue
            out[f.name] = getattr(self, f.name)
        if self.symmetries is not None:
            out["symmetries"] = self.symmetries.key()
        return out


def _specs() -> Iterator[tuple[Any, OptionSpec]]:
    for f in fields(AnalysisOptions):
        if "spec" in f.metadata:
            yield f, f.metadata["spec"]


def _check_table() -> None:
    """The dataclass declares exactly the table's scalar options, in its order and of its types."""
    kinds = {"str | None": str, "bool": bool, "float": float, "int": int}
    declared_here = [(f.name, kinds.get(str(f.type))) for f, _ in _specs()]
    if declared_here != [(f.name, f.kind) for f in OPTION_FIELDS]:
        raise TypeError(f"AnalysisOptions declares {declared_here}, the option table other fields")


_check_table()
