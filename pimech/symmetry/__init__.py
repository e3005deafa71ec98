"""Rotational symmetry: group algebra, deviation measures, the decision rule,
axis search and refinement, detection, and symmetries given by a person.

The public names are the result types, the group families and :func:`detect`;
the modules hold one concern each (``groups``, ``oracle``, ``rule``,
``refine``, ``candidates``, ``search``, ``review``, ``detect``, ``given``,
``known``).
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .detect import detect, frame_group
    from .groups import (
        FAMILIES,
        GROUP_TYPES,
        GroupFamily,
        can_contain,
        close_group,
        cyclic,
        dihedral,
        element_axes,
        family_of,
        group_order,
        name_of,
        parse_group,
        standard_group,
    )
    from .result import AxisTest, FoldTest, SymmetryGroup
    from .rule import Rule

#: Each public name and its module, loaded when first used (PEP 562): parsing given symmetries
#: (``symmetry.given``) must not load the search and its KD-trees.
EXPORTS = {
    "detect": "detect", "frame_group": "detect", "AxisTest": "result", "FoldTest": "result",
    "SymmetryGroup": "result", "Rule": "rule",
    **dict.fromkeys(("FAMILIES", "GROUP_TYPES", "GroupFamily", "can_contain", "close_group", "cyclic", "dihedral",
                     "element_axes", "family_of", "group_order", "name_of", "parse_group", "standard_group"),
                    "groups"),
}


def __getattr__(name: str) -> Any:
    if name not in EXPORTS:
        raise AttributeError(f"module 'pimech.symmetry' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{EXPORTS[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *EXPORTS])


class _Facade(types.ModuleType):
    """``pimech.symmetry.detect`` is the function, as the eager facade made it: importing the
    submodule of the same name must not bind the module over it."""

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, types.ModuleType) and EXPORTS.get(name) == name:
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Facade


__all__ = ["FAMILIES", "GROUP_TYPES", "AxisTest", "FoldTest", "GroupFamily", "Rule", "SymmetryGroup", "can_contain",
           "close_group", "cyclic", "detect", "dihedral", "element_axes", "family_of", "frame_group", "group_order",
           "name_of", "parse_group", "standard_group"]
