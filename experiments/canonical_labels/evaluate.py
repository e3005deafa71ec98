"""Scores, tables, the plot and ``results.json``; numpy and :mod:`pimech.metrics` only.

Rotation-only poses: every cloud was centred on the model's centre ``c``, so
an estimate ``R`` and the truth are both scored as the pose ``(R, −R c)`` that
puts ``c`` at the camera origin. MSSD then measures what the rotation error
does to the surface, with the object's true symmetries.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pimech import metrics

from .data import GROUP_TYPES, ObjectModel
from .schemes import SCHEMES

#: Accuracy thresholds (degrees) reported for the symmetry-aware rotation error.
ACCURACY_DEG = (5, 10, 15)

#: What the experiment must show (issue #12): the factor by which canonical labels
#: cut raw labels' median error on symmetric objects, and the noise band on C1.
REQUIRED_FACTOR = 5.0
C1_BAND = 0.10


@dataclass
class ObjectScores:
    """One object's errors under every scheme.

    Attributes
    ----------
    errors : dict scheme → (N,) float
        Symmetry-aware rotation errors, degrees.
    mssd : dict scheme → (N,) float
        MSSD errors, model units.
    """

    name: str
    group: str
    truth: str
    diameter: float
    seed: int = 0
    errors: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    mssd: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    detected: dict[str, str] = field(default_factory=dict)
    ambiguity_deg: dict[str, float] = field(default_factory=dict)
    final_loss: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0

    def summary(self, scheme: str) -> dict[str, float]:
        return summarize(self.errors[scheme], [metrics.mssd_recall(self.mssd[scheme], self.diameter)])

    def to_dict(self) -> dict[str, Any]:
        return {"group": self.group, "seed": self.seed, "truth": self.truth, "diameter": self.diameter,
                "detected": self.detected, "label_ambiguity_deg": self.ambiguity_deg,
                "final_train_loss": self.final_loss, "seconds": round(self.seconds, 1),
                "schemes": {s: self.summary(s) for s in self.errors}}


def score(obj: ObjectModel, estimates: NDArray[np.float64], truth: NDArray[np.float64]
          ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Symmetry-aware rotation errors (degrees) and MSSD errors of ``(N, 3, 3)`` model-frame estimates."""
    re = metrics.re_sym(estimates, truth, obj.symmetries)
    c = obj.vertices.mean(axis=0)
    t_est, t_gt = -estimates @ c, -truth @ c
    mssd = metrics.mssd(estimates, t_est, truth, t_gt, obj.vertices, obj.symmetries)
    return re, mssd


def summarize(errors: NDArray[np.float64], recalls: list[float]) -> dict[str, float]:
    """The issue's figures for pooled errors (degrees) and per-object MSSD recalls."""
    e = np.asarray(errors, float)
    out = {"median_deg": float(np.median(e)), "mean_deg": float(e.mean())}
    for th in ACCURACY_DEG:
        out[f"acc{th}"] = float((e < th).mean())
    out["mssd_recall"] = float(np.mean(recalls))
    return {k: round(v, 4) for k, v in out.items()}


def groups_of(objects: list[ObjectScores]) -> list[str]:
    """Group types present, in SPEC.md's order, others after."""
    present = {o.group for o in objects}
    return [g for g in GROUP_TYPES if g in present] + sorted(present - set(GROUP_TYPES))


def by_group(objects: list[ObjectScores], schemes: tuple[str, ...] = SCHEMES) -> dict[str, dict[str, Any]]:
    """``{scheme: {group: summary}}``: errors pooled over a group's objects, MSSD recall averaged."""
    out: dict[str, dict[str, Any]] = {}
    for s in schemes:
        out[s] = {}
        for g in groups_of(objects):
            members = [o for o in objects if o.group == g]
            out[s][g] = summarize(np.concatenate([o.errors[s] for o in members]),
                                  [metrics.mssd_recall(o.mssd[s], o.diameter) for o in members])
    return out


def claims(table: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The issue's claims, measured: factors per group and whether each holds."""
    raw, canon, sym = table["raw"], table["canonical"], table["symmetry_loss"]
    symmetric = [g for g in raw if g != "C1"]
    factor = {g: round(raw[g]["median_deg"] / max(canon[g]["median_deg"], 1e-9), 2) for g in symmetric}
    vs_loss = {g: round(canon[g]["median_deg"] / max(sym[g]["median_deg"], 1e-9), 3) for g in raw}
    out: dict[str, Any] = {
        "raw_over_canonical_median": factor,
        "canonical_over_symmetry_loss_median": vs_loss,
        "symmetric_cut_at_least_5x": {g: f >= REQUIRED_FACTOR for g, f in factor.items()},
    }
    if "C1" in raw:
        change = canon["C1"]["median_deg"] / raw["C1"]["median_deg"] - 1
        out["c1_canonical_vs_raw_change"] = round(change, 4)
        out["c1_within_10_percent"] = abs(change) <= C1_BAND
    out["canonical_at_least_as_good_as_symmetry_loss"] = {g: v <= 1.0 for g, v in vs_loss.items()}
    return out


# ------------------------------------------------------------------- writing
def results_json(objects: list[ObjectScores], command: str, seeds: list[int],
                 config: dict[str, Any]) -> dict[str, Any]:
    """The issue's ``results.json``; with several seeds the figures pool every seed's
    test poses, and ``per_seed`` holds each seed's own table."""
    table = by_group(objects)
    several = len(seeds) > 1
    out: dict[str, Any] = {
        "command": command, "seeds": seeds, "config": config, "schemes": table, "claims": claims(table),
        "objects": {(f"{o.name}@{o.seed}" if several else o.name): o.to_dict() for o in objects}}
    if several:
        out["per_seed"] = {str(s): by_group([o for o in objects if o.seed == s]) for s in seeds}
    return out


def markdown(results: dict[str, Any]) -> str:
    """The results table (Markdown) with the claims spelled out."""
    table, cl = results["schemes"], results["claims"]
    groups = list(table["raw"])
    lines = ["# Canonical labels: results", "", f"Command: `{results['command']}`", "",
             f"Seeds: {json.dumps(results['seeds'])}; configuration: {json.dumps(results['config'])}", "",
             "Symmetry-aware rotation error (degrees; median / mean), accuracy below 5°/10°/15°, "
             "BOP MSSD recall, on held-out poses:", "",
             "| group | scheme | median° | mean° | <5° | <10° | <15° | MSSD recall |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for g in groups:
        for s in table:
            r = table[s][g]
            lines.append(f"| {g} | {s} | {r['median_deg']:.2f} | {r['mean_deg']:.2f} | {r['acc5']:.3f} | "
                         f"{r['acc10']:.3f} | {r['acc15']:.3f} | {r['mssd_recall']:.3f} |")
    lines += ["", "## Claims, measured", "",
              "| group | raw ÷ canonical (median) | ≥ 5× | canonical ÷ symmetry loss (median) |",
              "|---|---:|:---:|---:|"]
    for g in groups:
        f = cl["raw_over_canonical_median"].get(g)
        ok = cl["symmetric_cut_at_least_5x"].get(g)
        lines.append(f"| {g} | {'—' if f is None else f'{f:.2f}'} | "
                     f"{'—' if ok is None else ('yes' if ok else '**no**')} | "
                     f"{cl['canonical_over_symmetry_loss_median'][g]:.3f} |")
    if "per_seed" in results:
        lines += ["", "Median error per seed (" + ", ".join(results["per_seed"]) + "):", "",
                  "| group | " + " | ".join(table) + " |", "|---|" + "---|" * len(table)]
        for g in groups:
            cells = [" / ".join(f"{results['per_seed'][k][s][g]['median_deg']:.1f}" for k in results["per_seed"])
                     for s in table]
            lines.append(f"| {g} | " + " | ".join(cells) + " |")
    if "c1_canonical_vs_raw_change" in cl:
        lines += ["", f"C1 (asymmetric): canonical vs raw median {100 * cl['c1_canonical_vs_raw_change']:+.1f} % "
                  f"({'within' if cl['c1_within_10_percent'] else '**outside**'} ±10 %)."]
    lines += ["", "## Per object", "",
              "| object | truth | pimech group | paper group | label ambiguity left° (raw / canonical / paper "
              "/ paper, right side) | seconds |", "|---|---|---|---|---|---:|"]
    for name, o in results["objects"].items():
        a = o["label_ambiguity_deg"]
        amb = " / ".join(f"{a[k]:.1f}" for k in ("raw", "canonical", "paper", "paper_right_side"))
        lines.append(f"| {name} | {o['truth']} {o['group']} | {o['detected']['canonical']} | "
                     f"{o['detected']['paper']} | {amb} | {o['seconds']:.0f} |")
    return "\n".join(lines) + "\n"


def plot(objects: list[ObjectScores], path: Path) -> None:
    """Error CDF per scheme, one panel per group type (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = groups_of(objects)
    cols = min(4, len(groups))
    rows = -(-len(groups) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows), squeeze=False, sharey=True)
    grid = np.logspace(-1, np.log10(180), 300)
    for ax, g in zip(axes.flat, groups, strict=False):
        members = [o for o in objects if o.group == g]
        for s in SCHEMES:
            e = np.concatenate([o.errors[s] for o in members])
            ax.plot(grid, (e[None, :] < grid[:, None]).mean(axis=1), label=s)
        ax.set_xscale("log")
        ax.set_xlim(0.1, 180)
        ax.set_ylim(0, 1)
        ax.set_title(g)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlabel("symmetry-aware rotation error (°)")
    for ax in axes.flat[len(groups):]:
        ax.axis("off")
    axes[0, 0].set_ylabel("fraction of test poses")
    axes.flat[0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
