"""A task that reports what its worker had imported before it ran: imports nothing itself."""

from __future__ import annotations

import sys

#: What a warm analysis worker holds before its first task, and dash, which it must not
#: (Open3D's Plotly drawing, loaded on first use only).
WARM_MODULES = ("open3d", "scipy.spatial", "trimesh", "fast_simplification", "pimech.datasets.analysis_task", "dash")


def imported(names: tuple[str, ...]) -> dict[str, bool]:
    """Whether each module of ``names`` is in this process's ``sys.modules``."""
    return {name: name in sys.modules for name in names}
