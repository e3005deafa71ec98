"""The four label schemes, and the symmetry-aware loss they are trained with.

Every scheme turns a true model-frame rotation ``R`` into a training target,
names the group its loss takes the minimum over (the identity alone for a
plain regression), and maps a network output back to a model-frame rotation
for evaluation:

=================  ======================================  ==================  ==============
scheme             target                                  loss group          back to model
=================  ======================================  ==================  ==============
``raw``            ``R``                                   {I}                 ``P``
``canonical``      ``canon(R V)`` (pimech, PA frame)       {I}                 ``P Vᵀ``
``symmetry_loss``  ``R``                                   pimech's group      ``P``
``paper``          ``canon_paper(V_p R)`` (as published)   {I}                 ``V_pᵀ P``
=================  ======================================  ==================  ==============

The loss is ``min_{S ∈ G} ‖P − T S‖²_F = 6 − 2 max_S tr(Pᵀ T S)`` — for a
continuous axis ``a`` the maximum over the angle is closed-form (as in
:mod:`pimech.canonical`): with ``M = Pᵀ T D``, ``max_θ tr(M R(a, θ)) =
√(A² + B²) + aᵀMa``, ``A = tr M − aᵀMa``, ``B = tr(M [a]×)``. Since
``‖P − Q‖²_F = 4 (1 − cos ∠(P, Q))`` the loss is a monotone function of
:func:`pimech.metrics.re_sym`. :func:`group_loss` takes the array module
(``numpy`` or ``jax.numpy``), so the same code trains and is tested.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

import pimech
from pimech.canonical import canonicalize
from pimech.metrics import Symmetries
from pimech.rotations import axis_angle
from pimech.symmetry.groups import close_group, name_of

from .data import ObjectModel

SCHEMES = ("raw", "canonical", "symmetry_loss", "paper")

#: Group elements per loss table: every finite group pimech names fits (I has 60;
#: C_n and D_n stop at ``max_fold``), so one compiled step serves every object.
K_MAX = 60

#: Gradient-safe square root: √(A² + B² + ε) is smooth where A = B = 0.
_EPS = 1e-12


@dataclass(frozen=True)
class LossGroup:
    """A group for :func:`group_loss`, padded to ``K_MAX`` elements with the identity.

    Attributes
    ----------
    elements : (K_MAX, 3, 3) float
    axis : (3,) float
        The continuous axis (zeros when there is none).
    has_axis : float
        1.0 with a continuous axis, else 0.0.
    """

    elements: NDArray[np.float64]
    axis: NDArray[np.float64]
    has_axis: float

    @classmethod
    def of(cls, discrete: list[NDArray[np.float64]] | NDArray[np.float64],
           axis: NDArray[np.float64] | None = None) -> LossGroup:
        elems = np.asarray(discrete, float).reshape(-1, 3, 3)
        if len(elems) > K_MAX:
            raise ValueError(f"a loss group holds at most {K_MAX} elements, got {len(elems)}")
        padded = np.concatenate([elems, np.broadcast_to(np.eye(3), (K_MAX - len(elems), 3, 3))])
        return cls(padded, np.zeros(3) if axis is None else np.asarray(axis, float), float(axis is not None))


IDENTITY = LossGroup.of([np.eye(3)])


def group_loss(xp: Any, pred: Any, target: Any, elements: Any, axis: Any, has_axis: Any) -> Any:
    """``min_{S ∈ G} ‖P − T S‖²_F`` per sample.

    Parameters
    ----------
    xp : module
        ``numpy`` or ``jax.numpy``.
    pred, target : (B, 3, 3)
    elements : (K, 3, 3)
    axis : (3,)
    has_axis : scalar, 0 or 1

    Returns
    -------
    (B,) float
    """
    m = xp.einsum("bji,bjk->bik", pred, target)          # Pᵀ T
    md = xp.einsum("bij,kjl->bkil", m, elements)           # Pᵀ T D
    trace = xp.einsum("bkii->bk", md)
    ama = xp.einsum("bkij,i,j->bk", md, axis, axis)
    big_a = trace - ama
    big_b = xp.einsum("bkij,ji->bk", md, _skew(xp, axis))
    about_axis = xp.sqrt(big_a**2 + big_b**2 + _EPS) + ama
    score = xp.where(has_axis > 0.5, about_axis, trace)
    return 6.0 - 2.0 * score.max(axis=1)


def _skew(xp: Any, a: Any) -> Any:
    zero = xp.zeros_like(a[0])
    return xp.stack([xp.stack([zero, -a[2], a[1]]), xp.stack([a[2], zero, -a[0]]),
                     xp.stack([-a[1], a[0], zero])])


# -------------------------------------------------------------------- schemes
@dataclass(frozen=True)
class Scheme:
    """One way of labelling: targets, the loss's group, and the way back.

    ``frame`` is the rotation ``F`` with ``target = canon(F-side product)``:
    model-frame estimates are ``P Fᵀ`` (``side="right"``) or ``Fᵀ P`` (``"left"``).
    """

    name: str
    frame: NDArray[np.float64]
    side: str
    discrete: list[NDArray[np.float64]]
    axes: list[NDArray[np.float64]]
    loss_group: LossGroup = IDENTITY
    detected: str = ""
    notes: dict[str, Any] = field(default_factory=dict)

    def targets(self, rotations: NDArray[np.float64]) -> NDArray[np.float64]:
        """Training targets ``(N, 3, 3)`` for true model-frame rotations ``(N, 3, 3)``."""
        moved = rotations @ self.frame if self.side == "right" else self.frame @ rotations
        if len(self.discrete) == 1 and not self.axes:
            return moved
        return canonicalize(moved, self.discrete, self.axes, validate=False).rotation

    def to_model(self, predictions: NDArray[np.float64]) -> NDArray[np.float64]:
        """Model-frame rotation estimates from network outputs ``(N, 3, 3)``."""
        ft = self.frame.T
        return predictions @ ft if self.side == "right" else ft @ predictions


def build_schemes(obj: ObjectModel, report: pimech.Report | None = None) -> dict[str, Scheme]:
    """The four schemes for one object (``report``: pimech's, made here if not given)."""
    if report is None:
        report = pimech.analyze((obj.vertices, obj.faces))
    group = report.require_symmetry()
    if len(group.continuous_axes) > 1:
        raise ValueError(f"{obj.name}: every rotation is a symmetry (SO3); there is no rotation to learn")
    v = report.rotation
    model_elements = [v @ d @ v.T for d in group.discrete]
    model_axis = v @ group.continuous_axes[0] if group.continuous_axes else None
    paper = paper_recipe(obj)
    return {
        "raw": Scheme("raw", np.eye(3), "right", [np.eye(3)], []),
        "canonical": Scheme("canonical", v, "right", list(group.discrete), list(group.continuous_axes),
                            detected=group.name),
        "symmetry_loss": Scheme("symmetry_loss", np.eye(3), "right", [np.eye(3)], [],
                                LossGroup.of(model_elements, model_axis), detected=group.name),
        "paper": paper,
    }


# --------------------------------------------------------- the paper's recipe
#: The paper's angular resolution Δθ.
PAPER_STEP_DEG = 5.0
#: Points in the paper's congruence test (the object point cloud P).
PAPER_POINTS = 2048
#: τ as a multiple of the Chamfer floor (the distance between two samples of the same surface).
PAPER_TAU_FLOOR = 2.0


def vertex_frame(vertices: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The paper's frame: unit masses at the vertices; eigenvectors as ``eigh`` returns them
    (ascending moments, solver signs), the last flipped only to make a rotation."""
    c = vertices.mean(axis=0)
    d = vertices - c
    tensor = np.eye(3) * (d**2).sum() - d.T @ d
    _, vecs = np.linalg.eigh(tensor)
    if np.linalg.det(vecs) < 0:
        vecs[:, 2] *= -1
    return c, vecs


def chamfer(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """The paper's bidirectional Chamfer distance (mean nearest-neighbour distances, both ways)."""
    return float(cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


def _valid_angles(points: NDArray[np.float64], axis: NDArray[np.float64], tau: float) -> list[float]:
    angles = PAPER_STEP_DEG * np.arange(1, round(360 / PAPER_STEP_DEG))
    tree = cKDTree(points)
    out = []
    for ang in angles:
        moved = points @ axis_angle(axis, np.radians(ang)).T
        d = tree.query(moved)[0].mean() + cKDTree(moved).query(points)[0].mean()
        if d < tau:
            out.append(float(ang))
    return out


def classify_axis(valid: list[float]) -> int | None:
    """The paper's per-axis class: ``None`` continuous, else the fold N (1: none).

    ``S = {0, 360/N, …}`` exactly gives N; all of Θ is continuous. The paper
    has no rule for other sets (e.g. 55°, 60°, 65° around a true 60° when τ is
    loose); here the largest N whose multiples are all valid is taken.
    """
    count = round(360 / PAPER_STEP_DEG) - 1
    if len(valid) == count:
        return None
    found = set(valid)
    for n in range(count + 1, 1, -1):
        step = 360 / n
        if step % PAPER_STEP_DEG:
            continue  # not on the grid: a 5° grid cannot see this N
        if all(step * k in found for k in range(1, n)):
            return n
    return 1


def paper_recipe(obj: ObjectModel, seed: int = 0, side: str = "left") -> Scheme:
    """The published recipe: vertex-mass frame, 5° congruence grid about the first two
    axes, Chamfer test, labels ``R_PA = V_p · R`` (left), back by ``V_pᵀ · P``.

    ``side="right"`` keeps everything but the multiplication (``R V_p``, back
    by ``P V_pᵀ``): a diagnostic that separates the paper's two faults.

    The last step picks, among the paper-equivalent labels ``R_PA S``, the one
    closest to the identity (pimech's rule): the paper's "geometric vectors
    and a reference direction" choose one representative too, and which one
    does not matter to a network as long as it is one per appearance.
    """
    import trimesh

    c, v = vertex_frame(obj.vertices)
    mesh = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    p = np.asarray(trimesh.sample.sample_surface(mesh, PAPER_POINTS, seed=seed)[0], float)
    q = np.asarray(trimesh.sample.sample_surface(mesh, PAPER_POINTS, seed=seed + 1)[0], float)
    p_pa, q_pa = (p - c) @ v, (q - c) @ v
    tau = PAPER_TAU_FLOOR * chamfer(p_pa, q_pa)
    axes = np.eye(3)
    folds = [classify_axis(_valid_angles(p_pa, axes[k], tau)) for k in (0, 1)]
    discrete, continuous = _paper_group(folds)
    name = "paper" if side == "left" else "paper_right_side"
    return Scheme(name, v, side, discrete, continuous, detected=name_of(discrete, continuous),
                  notes={"tau": tau, "folds": ["inf" if f is None else f for f in folds]})


def _paper_group(folds: list[int | None]) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    axes = np.eye(3)
    if folds[0] is None and folds[1] is None:
        return [np.eye(3)], [axes[0], axes[1]]
    for k in (0, 1):
        if folds[k] is None:
            other = folds[1 - k]
            flip = other is not None and other % 2 == 0
            return ([np.eye(3), axis_angle(axes[1 - k], np.pi)] if flip else [np.eye(3)]), [axes[k]]
    gens = [axis_angle(axes[k], 2 * np.pi / n) for k, n in enumerate(folds) if n is not None and n > 1]
    if not gens:
        return [np.eye(3)], []
    closed = close_group(gens, limit=60)
    if closed is None:  # inconsistent folds: keep the first axis's cyclic group
        n0 = folds[0] or 1
        closed = [axis_angle(axes[0], 2 * np.pi * j / n0) for j in range(n0)]
    return closed, []


def random_symmetries(symmetries: Symmetries, count: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """``(count, 3, 3)`` random rotation parts of true symmetries (an element, then a random angle)."""
    rot = symmetries.discrete[rng.integers(0, len(symmetries.discrete), count), :3, :3]
    if symmetries.continuous:
        rot = rot @ axis_angle(symmetries.continuous[0][0], rng.uniform(0, 2 * np.pi, count))
    return rot


def label_ambiguity(scheme: Scheme, symmetries: Symmetries, rng: np.random.Generator,
                    count: int = 2000) -> float:
    """Mean angle (degrees) between the labels of ``R`` and of an equivalent ``R S``.

    Zero when a scheme gives one label per appearance; for raw labels, the
    mean angle of the group's rotations.
    """
    from .data import random_rotations

    r = random_rotations(count, rng)
    a = scheme.targets(r)
    b = scheme.targets(r @ random_symmetries(symmetries, count, rng))
    cos = (np.einsum("nij,nij->n", a, b) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean())
