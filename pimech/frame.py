"""The principal (PA) frame: a reproducible function of the shape.

The eigenvectors of the inertia tensor fix the axes only up to sign, and not at
all inside an eigenspace of equal moments (every N≥3-fold prism, every
cylinder, every cube). pimech resolves both from the geometry:

1. it lists the *candidate frames* that inertia alone cannot tell apart: the
   four proper sign patterns; or, around a unique axis, the directions where
   the shape's smoothed angular mass profile peaks, times both signs of the
   axis; or, for isotropic inertia, the peaks of the spherical mass profile;
2. it scores each candidate by a *signature* made of geometric quantities
   measured in that frame (directional mass densities, third and fourth
   moments) and keeps the lexicographically greatest, entries closer than
   ``thresholds.signature`` counting as equal.

Every quantity involved is computed from weighted points that move rigidly with
the model, so moving the input moves every candidate with it and the same one
wins: the PA-frame geometry is the same point set. Candidates that tie exactly
are related by a symmetry of the shape, and either choice is equally correct.

**Colour.** In the appearance convention the signature ends with moments of
the colour (each CIELAB channel's first and second moments about the
centroid, :func:`pimech.appearance.surface_colours`): where the shape ties
candidates that its colour tells apart (a cube with one red face), the
colour chooses, and a moved copy with its colour gets the same frame. The
shape's entries come first, so a colour never overrides what the shape
decides.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations_with_replacement

import numpy as np
from numpy.typing import NDArray

from .thresholds import Thresholds, thresholds

_PAIR_A = np.array([0, 0, 0, 1, 1, 2])
_PAIR_B = np.array([0, 1, 2, 1, 2, 2])
_PAIR_INDEX = np.array([[0, 1, 2], [1, 3, 4], [2, 4, 5]])
# Probe directions of the signature, in the candidate frame: the axes, then
# the octant diagonals and a fixed spiral, so that no rotation of the frame
# (such as 180° about an axis) leaves every probe unchanged.
_PROBES = np.concatenate([
    np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0], [0, 0, -1], [-1, 0, 0], [0, -1, 0]], float),
    np.array([[x, y, z] for z in (1, -1) for y in (1, -1) for x in (1, -1)], float) / np.sqrt(3),
])
_MONOMIALS_3 = list(combinations_with_replacement(range(3), 3))
_MONOMIALS_4 = list(combinations_with_replacement(range(3), 4))


@dataclass(frozen=True)
class Frame:
    """A principal frame.

    Attributes
    ----------
    centroid : (3,) float
        Centre of mass of the mass model.
    rotation : (3, 3) float
        ``V``: columns are the PA axes in the model frame, det +1 — the
        principal axes, or the symmetry axes nearest to them.
    moments : (3,) float
        Principal moments, ascending.
    eigen_gaps : (2,) float
        ``(λ2−λ1)/λ3`` and ``(λ3−λ2)/λ3``.
    degeneracy : str
        ``"none"``, ``"axial"`` (two equal moments) or ``"isotropic"``.
    unique_axis : int or None
        Column of ``V`` that is the unique axis when ``degeneracy == "axial"``.
    origin : (3,) float
        The PA frame's origin: the centroid, or for a symmetric object the
        fixed point of its symmetry group nearest to the centroid.
    """

    centroid: NDArray[np.float64]
    rotation: NDArray[np.float64]
    moments: NDArray[np.float64]
    eigen_gaps: NDArray[np.float64]
    degeneracy: str
    unique_axis: int | None
    origin: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        if self.origin is None:
            object.__setattr__(self, "origin", self.centroid)

    @property
    def centre(self) -> NDArray[np.float64]:
        """The origin, typed as always set."""
        assert self.origin is not None
        return self.origin

    def with_axes(self, rotation: NDArray[np.float64], origin: NDArray[np.float64] | None = None) -> Frame:
        """The same frame statistics with other axes (and origin)."""
        return Frame(self.centroid, rotation, self.moments, self.eigen_gaps, self.degeneracy,
                     self.unique_axis, self.centre if origin is None else origin)


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.linalg.norm(v)


def perpendicular_basis(u: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Any right-handed orthonormal ``(p, q)`` with ``p × q = u``."""
    helper = np.eye(3)[int(np.argmin(np.abs(u)))]
    p = _unit(np.cross(helper, u))
    return p, np.cross(u, p)


class FrameSelector:
    """Geometric statistics of a shape, to list and rank candidate frames.

    Parameters
    ----------
    points : (n, 3) float
        Weighted evaluation points (model frame).
    weights : (n,) float
    centroid : (3,) float
    limits : Thresholds
    """

    def __init__(self, points: NDArray[np.float64], weights: NDArray[np.float64],
                 centroid: NDArray[np.float64], limits: Thresholds = thresholds,
                 colour: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float32]] | None = None) -> None:
        self.limits = limits
        self.colour_dipoles, self.colour_quadrupoles = np.zeros((0, 3)), np.zeros((0, 3, 3))
        x = points - centroid
        w = weights / weights.sum()
        rms = float(np.sqrt(np.einsum("i,ij,ij->", w, x, x)))
        self.scale = rms
        x = x / rms
        # Third and fourth moment tensors (normalised) through the six
        # quadratic monomials: two BLAS products instead of an (n, 81) einsum.
        # Beyond ``moment_points`` a fixed stride keeps them equivariant and cheap.
        mstep = max(1, x.shape[0] // limits.moment_points)
        xm, wm = x[::mstep], w[::mstep] / w[::mstep].sum()
        pairs = xm[:, _PAIR_A] * xm[:, _PAIR_B]
        t3_small = (pairs * wm[:, None]).T @ xm
        t4_small = (pairs * wm[:, None]).T @ pairs
        self.t3 = t3_small[_PAIR_INDEX][:, :, :]
        self.t4 = t4_small[_PAIR_INDEX][:, :, _PAIR_INDEX]
        step = max(1, x.shape[0] // limits.profile_points)
        xs, ws = x[::step], w[::step]
        r = np.linalg.norm(xs, axis=1)
        keep = r > 1e-9
        self.points = xs[keep]
        self.dirs = xs[keep] / r[keep, None]
        # Weight by ρ²: the profile follows where the mass is far from the
        # centre, which is what distinguishes orientations.
        om = ws[keep] * r[keep] ** 2
        self.omega = om / om.sum()
        if colour is not None:
            self._colour_moments(*colour, centroid, rms)

    def _colour_moments(self, points: NDArray[np.float64], weights: NDArray[np.float64], lab: NDArray[np.float32],
                        centroid: NDArray[np.float64], rms: float) -> None:
        """Per CIELAB channel, the first and (traceless) second moments of its deviation from the mean
        colour, over ``points`` scaled like the shape's (colour in units of 100 ΔE)."""
        w = weights / weights.sum()
        x = (points - centroid) / rms
        c = (lab.astype(np.float64) - w @ lab) / 100.0
        self.colour_dipoles = (c * w[:, None]).T @ x
        quad = np.einsum("nc,ni,nj->cij", c * w[:, None], x, x)
        self.colour_quadrupoles = quad - np.einsum("cii->c", quad)[:, None, None] * np.eye(3) / 3.0

    def colour_axes(self) -> list[NDArray[np.float64]]:
        """Directions the colour singles out: each channel's first moment, and the axis of its second
        moment that stands out most (candidate symmetry axes the shape alone does not fix)."""
        out: list[NDArray[np.float64]] = []
        scale = max(float(np.abs(self.colour_quadrupoles).max(initial=0.0)),
                    float(np.abs(self.colour_dipoles).max(initial=0.0)), 1e-300)
        for dipole, quad in zip(self.colour_dipoles, self.colour_quadrupoles, strict=True):
            values, vectors = np.linalg.eigh(quad)
            k = int(np.argmax(np.abs(values)))
            for d, size in ((dipole, np.linalg.norm(dipole)), (vectors[:, k], abs(values[k]))):
                if size > 1e-3 * scale:
                    out.append(_unit(d))
        return out

    # ------------------------------------------------------------------ profiles
    def sphere_profile(self, directions: NDArray[np.float64]) -> NDArray[np.float64]:
        """Spherical mass profile ``h(n) = Σ ω exp(κ(x̂·n − 1))`` for (k, 3) directions."""
        out = np.empty(directions.shape[0])
        for s in range(0, directions.shape[0], 256):
            d = directions[s:s + 256]
            out[s:s + 256] = np.exp(self.limits.sphere_kappa * (d @ self.dirs.T - 1.0)) @ self.omega
        return out

    def plane_directions(self, u: NDArray[np.float64], max_count: int = 48) -> list[NDArray[np.float64]]:
        """Directions ⊥ ``u`` where the angular mass profile about ``u`` peaks.

        The profile ``f(θ) = Σ_k c_k Re(H_k e^{-ikθ})`` is a smoothed angular
        density of the mass (weighted by in-plane radius²) built from the
        harmonics ``H_k = Σ ω e^{ikφ}``; for an N-fold shape only multiples of N
        survive and its peaks come in symmetry-related N-tuples.
        """
        p, q = perpendicular_basis(u)
        zeta = self.points @ p + 1j * (self.points @ q)
        rho = np.abs(zeta)
        ok = rho > 1e-9
        phase = zeta[ok] / rho[ok]
        weight = self.omega[ok] * rho[ok] ** 2
        harmonic_count = self.limits.harmonics
        k = np.arange(1, harmonic_count + 1)
        harmonics = np.empty(harmonic_count, dtype=complex)
        power = np.ones_like(phase)
        for i in range(harmonic_count):
            power = power * phase
            harmonics[i] = weight @ power
        taper = np.exp(-2.0 * (k / harmonic_count) ** 2)
        coef = taper * harmonics

        def f(theta: NDArray[np.float64], order: int = 0) -> NDArray[np.float64]:
            e = np.exp(-1j * np.outer(theta, k))
            return np.real((e * (-1j * k) ** order) @ coef)

        grid = np.linspace(0.0, 2 * np.pi, 2048, endpoint=False)
        values = f(grid)
        peaks = np.flatnonzero((values >= np.roll(values, 1)) & (values > np.roll(values, -1)))
        if peaks.size == 0:
            peaks = np.array([int(np.argmax(values))])
        theta = grid[peaks]
        for _ in range(16):  # Newton on f' = 0, from the grid peaks
            d1, d2 = f(theta, 1), f(theta, 2)
            step = np.where(d2 < 0, -d1 / np.where(d2 < 0, d2, -1.0), 0.0)
            theta = theta + np.clip(step, -0.01, 0.01)
        refined = f(theta)
        spread = float(np.sum(np.abs(coef))) + 1e-300
        best = refined.max()
        # Peaks closer than 1e-9 rad are one peak reached twice.
        theta, uniq = np.unique(np.round(np.mod(theta, 2 * np.pi), 9), return_index=True)
        refined = refined[uniq]
        tied = np.sort(np.mod(theta[refined >= best - self.limits.peak_tie * spread], 2 * np.pi))
        if tied.size >= 2:
            # Tied peaks of a mirror-symmetric shape come in mirror pairs, and
            # no geometric quantity can choose between mirror images. The
            # bisectors of consecutive peaks lie on the mirror planes (or, for
            # an n-fold shape without mirrors, form one n-fold orbit again).
            gaps = np.diff(np.r_[tied, tied[0] + 2 * np.pi])
            tied = tied + 0.5 * gaps
        angles = tied[:max_count]
        return [np.cos(t) * p + np.sin(t) * q for t in angles]

    def sphere_directions(self, max_count: int = 24) -> list[NDArray[np.float64]]:
        """Peaks of the spherical mass profile (isotropic inertia)."""
        grid = fibonacci_sphere(600)
        values = self.sphere_profile(grid)
        near = np.argsort(-(grid @ grid.T), axis=1)[:, 1:9]
        is_peak = values >= values[near].max(axis=1)
        starts = grid[is_peak]
        top = values[is_peak]
        starts = starts[top >= top.max() - 0.5 * (top.max() - values.min())]
        refined = []
        for n in starts:
            for _ in range(400):  # mean shift on the sphere converges to a peak
                kern = self.omega * np.exp(self.limits.sphere_kappa * (self.dirs @ n - 1.0))
                n_new = _unit(kern @ self.dirs)
                if np.linalg.norm(n_new - n) < 1e-15:
                    n = n_new
                    break
                n = n_new
            refined.append(n)
        cand = np.array(refined)
        vals = self.sphere_profile(cand)
        best = vals.max()
        out: list[NDArray[np.float64]] = []
        for i in np.argsort(-vals, kind="stable"):
            if vals[i] < best - self.limits.peak_tie * best:
                break
            if all(float(cand[i] @ o) < 1 - 1e-9 for o in out):  # drop duplicates
                out.append(cand[i])
            if len(out) >= max_count:
                break
        return out

    # ----------------------------------------------------------------- ranking
    def signature(self, rotation: NDArray[np.float64]) -> NDArray[np.float64]:
        """Geometric quantities measured in the candidate frame ``rotation``."""
        probes = self.sphere_profile(_PROBES @ rotation.T)
        t3 = np.einsum("abc,ai,bj,ck->ijk", self.t3, rotation, rotation, rotation)
        t4 = np.einsum("abcd,ai,bj,ck,dl->ijkl", self.t4, rotation, rotation, rotation, rotation)
        m3 = [t3[i] for i in _MONOMIALS_3]
        m4 = [t4[i] for i in _MONOMIALS_4]
        dipoles = (self.colour_dipoles @ rotation).ravel()
        quads = np.einsum("cab,ai,bj->cij", self.colour_quadrupoles, rotation, rotation)[:, _PAIR_A, _PAIR_B].ravel()
        return np.concatenate([probes / (probes.max() + 1e-300), m3, m4, dipoles, quads])

    def _greater(self, sig: NDArray[np.float64], than: NDArray[np.float64]) -> bool:
        """Is ``sig`` greater in the tolerant lexicographic order? The shape's entries first; where
        they tie within ``colour_tie`` (a float32 file's round-off) and the model has colour, the
        colour's entries decide, and only where those tie too, the shape's within ``signature``."""
        diff = sig - than
        order = [(diff, self.limits.signature)]
        shape = diff.size - self.colour_dipoles.size - 6 * self.colour_quadrupoles.shape[0]
        if shape < diff.size and np.all(np.abs(diff[:shape]) <= self.limits.colour_tie):
            order = [(diff[shape:], self.limits.signature), (diff[:shape], self.limits.signature)]
        for part, tolerance in order:
            big = np.flatnonzero(np.abs(part) > tolerance)
            if big.size:
                return bool(part[big[0]] > 0)
        return False

    def best(self, candidates: list[NDArray[np.float64]]) -> NDArray[np.float64]:
        """The candidate whose signature is greatest (tolerant lexicographic order, :meth:`_greater`)."""
        best_rot, best_sig = candidates[0], self.signature(candidates[0])
        for rot in candidates[1:]:
            sig = self.signature(rot)
            if self._greater(sig, best_sig):
                best_rot, best_sig = rot, sig
        return best_rot


def fibonacci_sphere(n: int) -> NDArray[np.float64]:
    """``n`` nearly uniform unit vectors (golden-angle spiral)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (3 - np.sqrt(5)) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


_PROBES = np.concatenate([_PROBES, fibonacci_sphere(11)])


def frame_about_axis(u: NDArray[np.float64], a: NDArray[np.float64], column: int) -> NDArray[np.float64]:
    """Proper frame with ``u`` in ``column`` (0 or 2) and ``a`` the next in-plane axis."""
    b = np.cross(u, a)
    if column == 2:
        return np.stack([a, b, u], axis=1)
    return np.stack([u, a, b], axis=1)


def principal_frame(tensor: NDArray[np.float64], centroid: NDArray[np.float64],
                    selector: FrameSelector, limits: Thresholds = thresholds) -> Frame:
    """The PA frame of a shape from its inertia tensor and geometry statistics."""
    moments, vecs = np.linalg.eigh(tensor)
    top = max(float(moments[2]), 1e-300)
    gaps = np.array([moments[1] - moments[0], moments[2] - moments[1]]) / top
    equal = gaps < limits.eigen_gap
    if np.linalg.det(vecs) < 0:
        vecs[:, 2] = -vecs[:, 2]

    candidates: list[NDArray[np.float64]] = []
    unique: int | None = None
    if not equal.any():
        degeneracy = "none"
        for signs in ((1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)):
            candidates.append(vecs * np.array(signs, dtype=float))
    elif equal.all():
        degeneracy = "isotropic"
        for u in selector.sphere_directions():
            for a in selector.plane_directions(u):
                candidates.append(frame_about_axis(u, a, 2))
    else:
        degeneracy = "axial"
        unique = 2 if equal[0] else 0
        u = vecs[:, unique]
        directions = selector.plane_directions(u)
        for sign in (1.0, -1.0):
            for a in directions:
                candidates.append(frame_about_axis(sign * u, a, unique))
    rotation = selector.best(candidates)
    return Frame(centroid, rotation, moments, gaps, degeneracy, unique)
