"""Rotational symmetry: group algebra, deviation measures, the decision rule,
axis search and refinement, detection, and symmetries given by a person.

The public names are the result types, the group families and :func:`detect`;
the modules hold one concern each (``groups``, ``oracle``, ``rule``,
``refine``, ``candidates``, ``search``, ``review``, ``detect``, ``given``,
``known``).
"""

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

__all__ = ["FAMILIES", "GROUP_TYPES", "AxisTest", "FoldTest", "GroupFamily", "Rule", "SymmetryGroup", "can_contain",
           "close_group", "cyclic", "detect", "dihedral", "element_axes", "family_of", "frame_group", "group_order",
           "name_of", "parse_group", "standard_group"]
