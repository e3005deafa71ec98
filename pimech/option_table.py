"""The analysis options' table: each scalar option's name, type, default and presentation.

Standard library only, so that a front end builds its parameters from it
without loading what an analysis needs: ``pimech poses --help`` never imports
numpy. :class:`pimech.options.AnalysisOptions` declares its fields from this
table (and checks at import that it declares exactly these).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from .errors import OptionError

#: The mass models (:mod:`pimech.mass`), in the order the ``inertia`` option lists them.
MASS_MODELS = ("surface", "volume", "vertices", "points")
#: The symmetry conventions: as a camera sees the model (its shape and its colour), or as a depth
#: sensor does (its shape alone); the same for a model that carries no colour.
CONVENTIONS = ("appearance", "geometry")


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


@dataclass(frozen=True)
class OptionField:
    """One scalar option, for front ends that build their parameters from the table."""

    name: str
    kind: type
    default: Any
    spec: OptionSpec


#: The scalar options, in declaration order (``symmetries``, a document, is not one).
OPTION_FIELDS: tuple[OptionField, ...] = (
    OptionField("inertia", str, None, OptionSpec(
        "mass model (default: surface for meshes, points for clouds)", choices=MASS_MODELS)),
    OptionField("symmetry", bool, True, OptionSpec("detect the rotational symmetry group")),
    OptionField("tolerance", float, 0.02, OptionSpec(
        "symmetry tolerance: a rotated copy must come back within this fraction of the diameter",
        low=0.0, high=0.5, open_low=True, open_high=True, needs_symmetry=True, unit=" of the diameter")),
    OptionField("detail_area", float, 0.15, OptionSpec(
        "fraction of the surface area that may deviate more (small details: notches, holes, lettering)",
        low=0.0, high=0.5, open_high=True, needs_symmetry=True)),
    OptionField("angle_step_deg", float, 5.0, OptionSpec(
        "step of the per-axis deviation profile, degrees", low=1.0, high=90.0, needs_symmetry=True,
        unit="°")),
    OptionField("max_fold", int, 24, OptionSpec(
        "largest N tested exactly as 360°/N", low=2, high=60, needs_symmetry=True)),
    OptionField("convention", str, None, OptionSpec(
        "symmetry as a camera sees it (appearance: shape and colour) or as a depth sensor does "
        "(geometry: shape alone); default: appearance for a model that carries colour",
        choices=CONVENTIONS, needs_symmetry=True)),
)
_BY_NAME = {f.name: f for f in OPTION_FIELDS}


def option_fields() -> list[OptionField]:
    """The scalar options in declaration order."""
    return list(OPTION_FIELDS)


def declared(name: str) -> Any:
    """The dataclass field of the option ``name``: its default, and its spec in the metadata."""
    option = _BY_NAME[name]
    return field(default=option.default, metadata={"spec": option.spec})
