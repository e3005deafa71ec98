"""Tasks that tests send to worker processes (module level, so that spawned workers import them)."""

from __future__ import annotations

import numpy as np
import open3d

from pimech.geometry import Geometry
from pimech.symmetry.oracle import SurfaceOracle
from tests.support import shapes


def open3d_threads_around_an_oracle() -> tuple[int, int]:
    """Open3D's thread limit in this process before and after a surface oracle is built."""
    before = open3d.utility.get_max_threads()
    vertices, faces = shapes.box(1.0, 2.0, 3.0)
    SurfaceOracle(Geometry(vertices, faces), np.zeros(3))
    return before, open3d.utility.get_max_threads()
