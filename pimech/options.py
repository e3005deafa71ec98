"""The analysis options: one frozen, self-validating type.

Each field carries its presentation (help text, range, choices) in its
metadata; the CLI flags (:func:`pimech.cli`), the FastAPI query parameters and
enums (``service``), the object id and the JSON report's ``options`` are all
built from this one table, so an option exists in exactly one place.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import MISSING, dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any

from .errors import OptionError
from .mass import MASS_MODELS, check_model, default_model
from .symmetry.given import GivenSymmetries

if TYPE_CHECKING:
    from .geometry import Geometry


@dataclass(frozen=True)
class OptionSpec:
    """How one option is presented and checked.

    ``low``/``high`` bound a number (``open_low``/``open_high``: strictly);
    ``choices`` list the allowed strings; ``needs_symmetry`` options only
    matter (and only enter the object id) when symmetry is detected.
    """

    help: str
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    choices: tuple[str, ...] | None = None
    needs_symmetry: bool = False
    unit: str = ""

    def describe_range(self) -> str:
        if self.low is None and self.high is None:
            return ""
        lo = "(" if self.open_low else "["
        hi = ")" if self.open_high else "]"
        return f"{lo}{self.low:g}, {self.high:g}{hi}"

    def check(self, name: str, value: Any) -> None:
        if self.choices is not None and value is not None and value not in self.choices:
            raise OptionError(name, f"must be one of {', '.join(self.choices)}, got {value!r}")
        if self.low is None or value is None:
            return
        bad = (not math.isfinite(value) or value < self.low or value > self.high
               or (self.open_low and value == self.low) or (self.open_high and value == self.high))
        if bad:
            raise OptionError(name, f"must be in {self.describe_range()}{self.unit}, got {value!r}")


def _option(default: Any, spec: OptionSpec) -> Any:
    return field(default=default, metadata={"spec": spec})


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
    symmetries : GivenSymmetries or None
        A symmetry set given by a person (BOP semantics); it replaces
        detection and enters the object id.
    """

    inertia: str | None = _option(None, OptionSpec(
        "mass model (default: surface for meshes, points for clouds)", choices=MASS_MODELS))
    symmetry: bool = _option(True, OptionSpec("detect the rotational symmetry group"))
    tolerance: float = _option(0.02, OptionSpec(
        "symmetry tolerance: a rotated copy must come back within this fraction of the diameter",
        low=0.0, high=0.5, open_low=True, open_high=True, needs_symmetry=True, unit=" of the diameter"))
    detail_area: float = _option(0.15, OptionSpec(
        "fraction of the surface area that may deviate more (small details: notches, holes, lettering)",
        low=0.0, high=0.5, open_high=True, needs_symmetry=True))
    angle_step_deg: float = _option(5.0, OptionSpec(
        "step of the per-axis deviation profile, degrees", low=1.0, high=90.0, needs_symmetry=True,
        unit="°"))
    max_fold: int = _option(24, OptionSpec(
        "largest N tested exactly as 360°/N", low=2, high=60, needs_symmetry=True))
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
        """The options with the mass model chosen and checked for ``geometry``."""
        model = self.inertia or default_model(geometry)
        check_model(geometry, model)
        return self if model == self.inertia else replace(self, inertia=model)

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


@dataclass(frozen=True)
class OptionField:
    """One scalar option, for front ends that build their parameters from the table."""

    name: str
    kind: type
    default: Any
    spec: OptionSpec


def option_fields() -> list[OptionField]:
    """The scalar options in declaration order (``symmetries`` is a document, not a scalar)."""
    kinds = {"str | None": str, "bool": bool, "float": float, "int": int}
    out = []
    for f, spec in _specs():
        default = None if f.default is MISSING else f.default
        out.append(OptionField(f.name, kinds[str(f.type)], default, spec))
    return out
