"""Rotational symmetry: group algebra, deviation measures, the decision rule,
axis search and refinement, detection, and symmetries given by a person.

The public names are the result types and :func:`detect`; the modules hold
one concern each (``groups``, ``oracle``, ``rule``, ``refine``,
``candidates``, ``search``, ``detect``, ``given``).
"""

from .detect import detect
from .groups import (
           GROUP_TYPES,
           can_contain,
           close_group,
           cyclic,
           dihedral,
           group_order,
           name_of,
           parse_group,
           standard_group,
)
from .result import AxisTest, FoldTest, SymmetryGroup
from .rule import Rule

__all__ = ["GROUP_TYPES", "AxisTest", "FoldTest", "Rule", "SymmetryGroup", "can_contain", "close_group", "cyclic",
           "detect",
           "dihedral", "group_order", "name_of", "parse_group", "standard_group"]
