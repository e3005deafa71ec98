"""A small PointNet rotation regressor in JAX, trained for every scheme at once.

Network (after Qi et al. 2017, without the input transforms): a shared
per-point MLP 3 → 64 → 64 → 128 (ReLU), max- and mean-pooled over the points
(the mean carries the cloud's moments, which the max alone learns slowly),
and a head 256 → 128 → 6 giving a rotation in the continuous 6D
representation (Zhou et al. 2019: Gram–Schmidt on two predicted columns).

The schemes are copies of the network from one initialisation, trained on the
same batches in the same order with the same optimiser (Adam; linear warm-up,
then cosine decay), in one compiled step: they differ only in their targets
and loss groups. XLA runs single-threaded (set by the caller, see
:mod:`experiments.canonical_labels.run`), which is as fast per step on these
small matrices as two threads, lets one process per core train objects side
by side, and makes every number reproducible bit for bit.

JAX is an optional extra (``pip install 'pimech[experiments]'``); nothing
else in the experiment imports it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .schemes import LossGroup, group_loss

WIDTHS = (64, 64, 128)
HEAD = 128


@dataclass(frozen=True)
class Budget:
    """How much training each object gets (the same for every scheme).

    ``steps`` of ``batch`` clouds; the step size ramps up over ``warmup``
    steps to ``learning_rate`` and decays to zero by a cosine.
    """

    steps: int
    batch: int = 32
    learning_rate: float = 2e-3
    warmup: int = 300


def six_d_to_rotation(x: Any, xp: Any) -> Any:
    """``(B, 6)`` → ``(B, 3, 3)``: Gram–Schmidt on the two columns, the third their cross product."""
    a1, a2 = x[:, :3], x[:, 3:]
    b1 = a1 / xp.sqrt((a1**2).sum(axis=1, keepdims=True) + 1e-12)
    a2 = a2 - (b1 * a2).sum(axis=1, keepdims=True) * b1
    b2 = a2 / xp.sqrt((a2**2).sum(axis=1, keepdims=True) + 1e-12)
    return xp.stack([b1, b2, xp.cross(b1, b2)], axis=2)


def _init(key: Any, jax: Any) -> dict[str, Any]:
    jnp = jax.numpy
    sizes = [3, *WIDTHS]
    keys = jax.random.split(key, len(WIDTHS) + 2)
    # He initialisation for the ReLU layers; the output layer at the scale
    # 1/√fan-in, so the first rotations are spread, not all the identity.
    params: dict[str, Any] = {}
    for k, (a, b) in enumerate(itertools.pairwise(sizes)):
        params[f"point{k}"] = (jax.random.normal(keys[k], (a, b)) * np.sqrt(2 / a), jnp.zeros(b))
    pooled = 2 * WIDTHS[-1]
    params["head0"] = (jax.random.normal(keys[-2], (pooled, HEAD)) * np.sqrt(2 / pooled), jnp.zeros(HEAD))
    params["head1"] = (jax.random.normal(keys[-1], (HEAD, 6)) * np.sqrt(1 / HEAD), jnp.zeros(6))
    return params


def _features(params: dict[str, Any], points: Any, jnp: Any) -> Any:
    """``(B, n, 3)`` clouds → ``(B, 6)`` raw outputs."""
    h = points
    for k in range(len(WIDTHS)):
        w, b = params[f"point{k}"]
        h = jnp.maximum(h @ w + b, 0.0)
    h = jnp.concatenate([h.max(axis=1), h.mean(axis=1)], axis=1)
    w, b = params["head0"]
    h = jnp.maximum(h @ w + b, 0.0)
    w, b = params["head1"]
    return h @ w + b


class Trainer:
    """Compiled once per budget; trains S schemes of one object together, then predicts."""

    def __init__(self, budget: Budget) -> None:
        import jax
        import optax

        self.jax, self.budget = jax, budget
        jnp = jax.numpy
        schedule = optax.warmup_cosine_decay_schedule(0.0, budget.learning_rate,
                                                      min(budget.warmup, budget.steps // 4), budget.steps)
        self.optimizer = optax.adam(schedule)

        def losses(params: tuple[Any, ...], points: Any, targets: Any, elements: Any, axis: Any,
                   has_axis: Any) -> Any:
            # One network per scheme, unrolled rather than vmapped: XLA's CPU
            # batched matmuls are ~30 % slower than the separate products.
            return jnp.stack([
                group_loss(jnp, six_d_to_rotation(_features(p, points, jnp), jnp), targets[k], elements[k], axis[k],
                           has_axis[k]).mean()
                for k, p in enumerate(params)])

        def objective(params: tuple[Any, ...], *batch: Any) -> tuple[Any, Any]:
            values = losses(params, *batch)
            return values.sum(), values

        def step(params: tuple[Any, ...], state: Any, *batch: Any) -> Any:
            # The schemes' parameters are disjoint, so the gradient of the sum is
            # each scheme's own gradient; Adam is elementwise, so one optimiser
            # over the tuple is one optimiser per scheme.
            grads, values = jax.grad(objective, has_aux=True)(params, *batch)
            updates, state = self.optimizer.update(grads, state, params)
            return optax.apply_updates(params, updates), state, values

        self._step = jax.jit(step)
        self._outputs = jax.jit(lambda params, x: jnp.stack([_features(p, x, jnp) for p in params]))

    def train(self, points: NDArray[np.float32], targets: NDArray[np.float64], groups: list[LossGroup],
              seed: int) -> tuple[Any, NDArray[np.float64]]:
        """Train on ``points (N, n, 3)`` with ``targets (S, N, 3, 3)``.

        Returns the parameters and the loss curve ``(steps, S)``.
        """
        jax, jnp = self.jax, self.jax.numpy
        schemes = len(groups)
        one = _init(jax.random.PRNGKey(seed), jax)
        params = tuple(jax.tree_util.tree_map(jnp.copy, one) for _ in range(schemes))
        state = self.optimizer.init(params)
        elements = jnp.asarray(np.stack([g.elements for g in groups]), jnp.float32)
        axis = jnp.asarray(np.stack([g.axis for g in groups]), jnp.float32)
        has_axis = jnp.asarray([g.has_axis for g in groups], jnp.float32)
        pts, tgt = jnp.asarray(points), jnp.asarray(targets, jnp.float32)
        # Batches drawn in epochs (every cloud once per epoch), the same for every scheme.
        rng = np.random.default_rng(seed)
        batch = self.budget.batch
        per_epoch = max(1, len(points) // batch)
        order = rng.permutation(len(points))
        values = []
        for s in range(self.budget.steps):
            if s and s % per_epoch == 0:
                order = rng.permutation(len(points))
            idx = jnp.asarray(order[(s % per_epoch) * batch:][:batch])
            params, state, value = self._step(params, state, pts[idx], tgt[:, idx], elements, axis, has_axis)
            values.append(value)  # kept on the device: no sync per step
        return params, np.asarray(jnp.stack(values), dtype=np.float64)

    def predict(self, params: Any, points: NDArray[np.float32], chunk: int = 512) -> NDArray[np.float64]:
        """``(S, N, 3, 3)`` rotations for ``points (N, n, 3)``; the 6D outputs are
        orthonormalised in float64, so the estimates are rotations to ~1e-12."""
        raw = np.concatenate([np.asarray(self._outputs(params, self.jax.numpy.asarray(points[s:s + chunk])))
                              for s in range(0, len(points), chunk)], axis=1).astype(np.float64)
        return six_d_to_rotation(raw.reshape(-1, 6), np).reshape(raw.shape[0], -1, 3, 3)
