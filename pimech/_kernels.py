"""Fused per-pose loops (numba), one pass over memory: frame changes and canonicalisation,
each validating its poses as it goes.

numpy needs a pass over the (N, 3, 3) array per elementary step (validate,
score, pick, multiply), and a batched 3×3 matmul already costs ~45 ms per
million poses on a 2-core machine; compiled, the whole canonicalisation is one
pass. Without numba, :mod:`pimech.canonical` uses its numpy path. The scores
and the tie rule are those of the numpy path (lowest index within ``tie`` of
the maximum), so both give the same labels.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

njit: Any
try:
    import numba
    from numba import njit, prange
except ImportError:  # pragma: no cover - exercised where numba is missing
    njit = None
else:
    # numba tries TBB first and, where an older TBB is installed (2021.5 and earlier), warns on
    # every first parallel launch that it disabled it: a warning no user can act on. OpenMP
    # (libgomp, which Open3D loads anyway) runs these kernels as well, then numba's own workqueue.
    # Only where the application has not chosen (NUMBA_THREADING_LAYER[_PRIORITY]) is this set.
    if not {"NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY"} & set(os.environ):
        numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]  # type: ignore[attr-defined]


def _writable(folder: Path) -> bool:
    """Whether ``folder`` can be written, or created in its nearest existing parent."""
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return os.access(folder, os.W_OK)


def _cache_dir() -> str | None:
    """Where numba can cache these kernels when neither its defaults can: an install
    that is read-only (next to this file) and a HOME that is not writable (its
    ``~/.cache/numba``). ``None`` when a default works or NUMBA_CACHE_DIR is set."""
    if os.environ.get("NUMBA_CACHE_DIR") or _writable(Path(__file__).parent / "__pycache__"):
        return None
    user = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba"
    if _writable(user):
        return None
    return str(Path(tempfile.gettempdir()) / f"pimech-numba-{os.getuid() if hasattr(os, 'getuid') else 0}")


if njit is not None and (_fallback := _cache_dir()) is not None:
    # Read by numba's cache locators when a function is first cached.
    numba.config.CACHE_DIR = _fallback  # type: ignore[attr-defined]

if njit is not None:

    @njit(cache=True, inline="always")
    def _proper(r, p, orth_tol):  # pragma: no cover - compiled
        """Is pose ``p`` finite, orthonormal within ``orth_tol`` and of det +1?"""
        for i in range(3):
            for j in range(3):
                if not math.isfinite(r[p, i, j]):
                    return False
        for i in range(3):
            for j in range(3):
                dot = r[p, i, 0] * r[p, j, 0] + r[p, i, 1] * r[p, j, 1] + r[p, i, 2] * r[p, j, 2]
                if abs(dot - (1.0 if i == j else 0.0)) > orth_tol:
                    return False
        det = (r[p, 0, 0] * (r[p, 1, 1] * r[p, 2, 2] - r[p, 1, 2] * r[p, 2, 1])
               - r[p, 0, 1] * (r[p, 1, 0] * r[p, 2, 2] - r[p, 1, 2] * r[p, 2, 0])
               + r[p, 0, 2] * (r[p, 1, 0] * r[p, 2, 1] - r[p, 1, 1] * r[p, 2, 0]))
        return det > 0

    @njit(cache=True, inline="always")
    def _relative(r, p, ref_t, use_ref, orth_tol, m, bad):  # pragma: no cover - compiled
        """Validate pose ``p``; if proper, ``m = R_refᵀ R_p`` (or ``R_p``) and True, else ``bad[p] = 1``."""
        if not _proper(r, p, orth_tol):
            bad[p] = 1
            return False
        for i in range(3):
            for j in range(3):
                if use_ref:
                    m[i, j] = (ref_t[i, 0] * r[p, 0, j] + ref_t[i, 1] * r[p, 1, j]
                               + ref_t[i, 2] * r[p, 2, j])
                else:
                    m[i, j] = r[p, i, j]
        return True

    @njit(cache=True, inline="always")
    def _first_within(scores, tie):  # pragma: no cover - compiled
        top = scores.max()
        for e in range(scores.shape[0]):
            if scores[e] >= top - tie:
                return e
        return 0

    @njit(parallel=True, cache=True)
    def canonical_finite(r, ref_t, use_ref, elems, out, index, bad, orth_tol, tie):  # pragma: no cover
        k = elems.shape[0]
        for p in prange(r.shape[0]):
            m = np.empty((3, 3))
            if not _relative(r, p, ref_t, use_ref, orth_tol, m, bad):
                continue
            scores = np.empty(k)
            for e in range(k):  # tr(M S)
                s = 0.0
                for i in range(3):
                    for j in range(3):
                        s += m[i, j] * elems[e, j, i]
                scores[e] = s
            best = _first_within(scores, tie)
            index[p] = best
            for i in range(3):
                for j in range(3):
                    out[p, i, j] = (r[p, i, 0] * elems[best, 0, j] + r[p, i, 1] * elems[best, 1, j]
                                    + r[p, i, 2] * elems[best, 2, j])

    @njit(parallel=True, cache=True)
    def canonical_axis(r, ref_t, use_ref, elems, axis, out, index, angle, bad,
                       orth_tol, tie):  # pragma: no cover
        k = elems.shape[0]
        a0, a1, a2 = axis[0], axis[1], axis[2]
        for p in prange(r.shape[0]):
            m = np.empty((3, 3))
            if not _relative(r, p, ref_t, use_ref, orth_tol, m, bad):
                continue
            scores = np.empty(k)
            thetas = np.empty(k)
            md = np.empty((3, 3))
            for e in range(k):  # max over θ of tr(M D R(a, θ)) = hypot(A, B) + aᵀ M D a
                for i in range(3):
                    for j in range(3):
                        md[i, j] = (m[i, 0] * elems[e, 0, j] + m[i, 1] * elems[e, 1, j]
                                    + m[i, 2] * elems[e, 2, j])
                ama = 0.0
                for i in range(3):
                    ama += axis[i] * (md[i, 0] * a0 + md[i, 1] * a1 + md[i, 2] * a2)
                big_a = md[0, 0] + md[1, 1] + md[2, 2] - ama
                big_b = (md[0, 1] * a2 - md[0, 2] * a1 + md[1, 2] * a0 - md[1, 0] * a2
                         + md[2, 0] * a1 - md[2, 1] * a0)  # tr(MD [a]x)
                amp = math.hypot(big_a, big_b)
                scores[e] = amp + ama
                thetas[e] = math.atan2(big_b, big_a) if amp > tie else 0.0
            best = _first_within(scores, tie)
            theta = thetas[best]
            index[p] = best
            angle[p] = theta
            c, s = math.cos(theta), math.sin(theta)
            # Rodrigues: R(a, θ) = c I + s [a]x + (1 − c) a aᵀ.
            rot = np.empty((3, 3))
            for i in range(3):
                for j in range(3):
                    rot[i, j] = (c if i == j else 0.0) + (1 - c) * axis[i] * axis[j]
            rot[0, 1] -= s * a2
            rot[0, 2] += s * a1
            rot[1, 0] += s * a2
            rot[1, 2] -= s * a0
            rot[2, 0] -= s * a1
            rot[2, 1] += s * a0
            for i in range(3):
                for j in range(3):
                    v = 0.0
                    for q in range(3):
                        rd = (r[p, i, 0] * elems[best, 0, q] + r[p, i, 1] * elems[best, 1, q]
                              + r[p, i, 2] * elems[best, 2, q])
                        v += rd * rot[q, j]
                    out[p, i, j] = v

    @njit(parallel=True, cache=True)
    def change_frame(r, t, v, c, inverse, out_r, out_t, bad, orth_tol):  # pragma: no cover - compiled
        """Validate each pose and change its frame in the same pass over memory.

        ``R V`` and ``t + R c``, or with ``inverse`` ``R Vᵀ`` and ``t − (R Vᵀ) c``.
        ``bad[p]`` is 1 for a pose that is not a proper rotation with a finite
        translation. A translation that overflows is left for the caller to refuse,
        as numpy's path leaves it (:func:`pimech.labels.convert`).
        """
        for p in prange(r.shape[0]):
            ok = _proper(r, p, orth_tol)
            for i in range(3):
                if not math.isfinite(t[p, i]):
                    ok = False
            if not ok:
                bad[p] = 1
                continue
            for i in range(3):
                for j in range(3):
                    if inverse:
                        out_r[p, i, j] = r[p, i, 0] * v[j, 0] + r[p, i, 1] * v[j, 1] + r[p, i, 2] * v[j, 2]
                    else:
                        out_r[p, i, j] = r[p, i, 0] * v[0, j] + r[p, i, 1] * v[1, j] + r[p, i, 2] * v[2, j]
            for i in range(3):
                if inverse:
                    out_t[p, i] = t[p, i] - (out_r[p, i, 0] * c[0] + out_r[p, i, 1] * c[1] + out_r[p, i, 2] * c[2])
                else:
                    out_t[p, i] = t[p, i] + (r[p, i, 0] * c[0] + r[p, i, 1] * c[1] + r[p, i, 2] * c[2])

AVAILABLE = njit is not None
