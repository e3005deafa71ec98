"""Refining a symmetry axis — its direction *and* its position — on the geometry.

A hypothesis is a rotation by fixed angles ``θ_k`` (exactly 360°/N, or a few
generic angles for a continuous symmetry) about a line ``(u, p)``. The line is
refined by Gauss-Newton on point-to-plane residuals: each moved sample
``z = R(u, θ)(x − p) + p`` is compared with the tangent plane at its closest
surface point, ``r = n · (z − y)``, the point-to-plane ICP objective with the
rotation angle held fixed (so a continuous symmetry cannot slide back to the
identity, and an N-fold one stays exactly N-fold). Residuals are weighted by
Tukey's biweight on the distance with a graduated scale — wide at first
(every sample pulls: the broad basin), then shrinking to three robust
standard deviations — so the samples that land on a detail (a notch, a hole)
stop pulling the axis after the first iterations. Every step is one batched
closest-point query; the Jacobian is formed by finite differences of the
motion, which needs no query.

Three parametrisations: ``free`` (two angles of the direction, two offsets of
the position across it: any axis), ``flip`` (a direction turning about a
given main axis and a position sliding along it: the 2-fold axes of a
dihedral group, which must meet the main axis at a right angle), and
``pinned`` (the two offsets only: a direction the colour fixes exactly where
the shape leaves it free, so that the shape's ill-conditioned fit cannot turn
it off a colour pattern, see :class:`~.lines.Line`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ..frame import perpendicular_basis
from ..rotations import axis_angle
from ..thresholds import thresholds
from .lines import Line
from .oracle import SurfaceOracle, move


def _free(line: Line, scale: float) -> Callable[[NDArray[np.float64]], Line]:
    e1, e2 = perpendicular_basis(line.u)

    def make(x: NDArray[np.float64]) -> Line:
        u = line.u + x[0] * e1 + x[1] * e2
        return Line(u / np.linalg.norm(u), line.p + scale * (x[2] * e1 + x[3] * e2))

    return make


def _pinned(line: Line, scale: float) -> Callable[[NDArray[np.float64]], Line]:
    e1, e2 = perpendicular_basis(line.u)

    def make(x: NDArray[np.float64]) -> Line:
        return Line(line.u, line.p + scale * (x[0] * e1 + x[1] * e2), pinned=True)

    return make


def _flip(line: Line, main: Line, scale: float) -> Callable[[NDArray[np.float64]], Line]:
    def make(x: NDArray[np.float64]) -> Line:
        return Line(axis_angle(main.u, x[0]) @ line.u, line.p + scale * x[1] * main.u)

    return make


def refine(oracle: SurfaceOracle, line: Line, angles: NDArray[np.float64], diameter: float, *,
           which: str = "refine", iterations: int = thresholds.full_iterations, main: Line | None = None) -> Line:
    """Refine ``line`` so that rotations by ``angles`` about it fit the shape best.

    With ``main`` given, the line is a 2-fold candidate perpendicular to the
    main axis and meeting it (``flip``), else any line (``free``). The result
    is remembered by the oracle: a close call's reruns refine the same lines.
    """
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    inputs: tuple[NDArray[np.float64], ...] = (line.u, line.p, angles,
                                               np.array([diameter, iterations, line.pinned], float))
    if main is not None:
        inputs += (main.u, main.p)

    def compute() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        found = _refine(oracle, line, angles, diameter, which, iterations, main)
        return found.u, found.p

    u, p = oracle.remembered(f"refine:{which}", main is not None, inputs, compute)
    return Line(u.copy(), p.copy(), line.pinned and main is None)


def _refine(oracle: SurfaceOracle, line: Line, angles: NDArray[np.float64], diameter: float, which: str,
            iterations: int, main: Line | None) -> Line:
    x_samples = oracle.samples[which]
    eps = 1e-7
    for it in range(iterations):
        if main is not None:
            make = _flip(line, main, diameter)
        else:
            make = _pinned(line, diameter) if line.pinned else _free(line, diameter)
        n_params = 4 if main is None and not line.pinned else 2
        rot, cen = line.rotations(angles)
        z = move(x_samples, rot, cen).reshape(-1, 3)
        # The last iterations (and only they) ask exact closest points: the
        # first ones move far and need only the dense sampling's answer.
        near, normal = oracle.closest(z, exact=which != "coarse" and it >= iterations - thresholds.exact_iterations)
        offset = z - near
        residual = np.einsum("ij,ij->i", normal, offset)
        dist = np.linalg.norm(offset, axis=1)
        scale = max(3.0 * 1.4826 * float(np.median(np.abs(residual))), thresholds.scale_floor * diameter,
                    thresholds.scale_start * diameter * thresholds.anneal**it)
        weight = np.where(dist < scale, (1.0 - (dist / scale) ** 2) ** 2, 0.0)
        if weight.sum() < 6:
            break
        jac = np.empty((z.shape[0], n_params))
        for j in range(n_params):
            step = np.zeros(n_params)
            step[j] = eps
            moved = make(step)
            r2, c2 = moved.rotations(angles)
            jac[:, j] = np.einsum("ij,ij->i", normal, move(x_samples, r2, c2).reshape(-1, 3) - z) / eps
        h = jac.T @ (weight[:, None] * jac)
        g = jac.T @ (weight * residual)
        damping = 1e-9 * max(float(np.trace(h)), 1e-300)
        try:
            delta = -np.linalg.solve(h + damping * np.eye(n_params), g)
        except np.linalg.LinAlgError:
            break
        turn, shift = thresholds.max_turn, thresholds.max_shift
        limits = np.array([turn, shift] if main is not None else [shift, shift] if line.pinned
                          else [turn, turn, shift, shift])
        delta *= min(1.0, float(np.min(limits / np.maximum(np.abs(delta), 1e-300))))
        line = make(delta)
        if np.abs(delta).max() < 1e-10:
            break
    return line
