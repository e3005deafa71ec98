"""Testing axis hypotheses: which rotations about a line are symmetries.

Cost is kept bounded by testing cheaply first: every fold 2…``max_fold`` and
the continuous hypothesis are *screened* on the coarse sampling after a
quick refinement of the line, with the limits relaxed by
``thresholds.coarse_slack``; only the survivors are refined fully and
*decided* on the fine sampling (exact distances for meshes). An N-fold axis
must pass at every multiple ``k·360°/N`` (an angle near a symmetry angle
passes too: a 12-gon rotated by 360°/13 is off by 2.3° only, and the error
of a wrong N grows with k). A continuous axis must pass at six generic
angles and its whole coarse profile must pass.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..frame import perpendicular_basis
from ..rotations import axis_angle
from ..thresholds import thresholds
from .evidence import Evidence
from .lines import Line
from .oracle import SurfaceOracle, move
from .refine import refine
from .regions import locate
from .result import FoldTest
from .rule import Rule, Statistics, fits_better, prefer_subgroup


@dataclass
class Verdict:
    """What the tests about one line found (local model coordinates)."""

    line: Line
    kind: str  # "continuous" | "discrete" | "none"
    fold: int | None
    exact: bool = False
    tests: list[FoldTest] = field(default_factory=list)
    profile: dict[str, list[float]] = field(default_factory=dict)

    @property
    def rank(self) -> float:
        """∞ for a continuous axis, N for an N-fold one, 1 for none."""
        return np.inf if self.kind == "continuous" else float(self.fold or 1)


def _quick() -> dict[str, Any]:
    """The quick refinement of a screen: the coarse samples, few iterations."""
    return {"which": "coarse", "iterations": thresholds.quick_iterations}


@dataclass
class _AxisSearch:
    """One axis's search: its start and screened lines, the folds still candidates, and what the
    continuous test left (``need_exact``: only exact folds; ``rival``: the mean a fold must beat;
    ``shared``: the refined continuous line, which N ≥ 3 folds share); the tests so far, and the
    accepted ``(fold, line, test, exact)``."""

    start: Line
    lines: dict[int | None, Line]
    folds: list[int]
    need_exact: bool = False
    rival: float | None = None
    shared: Line | None = None
    tests: list[FoldTest] = field(default_factory=list)
    accepted: list[tuple[int | None, Line, FoldTest, bool]] = field(default_factory=list)


class Search:
    """Symmetry tests for one shape."""

    def __init__(self, oracle: SurfaceOracle, rule: Rule, diameter: float, step_deg: float,
                 max_fold: int) -> None:
        self.oracle, self.rule, self.diameter = oracle, rule, diameter
        self.step_deg, self.max_fold = step_deg, max_fold

    # ---------------------------------------------------------------- measures
    def statistics(self, line: Line, angles: NDArray[np.float64], which: str, exact: bool | None = None
                   ) -> Statistics:
        rot, cen = line.rotations(angles)
        return self.rule.statistics(self.oracle.deviations(rot, cen, which, exact))

    def _record(self, fold: int | None, angles_deg: NDArray[np.float64], stats: Statistics,
                evidence: Evidence | None = None) -> FoldTest:
        """The worst of the angles that decide ``fold``; ``evidence`` where the deviations were located."""
        margins = self.rule.margin(stats)
        worst = int(np.argmin(margins))
        firm = bool(np.all(self.rule.firm(stats)))
        if evidence is not None and evidence.detail_like() and bool(np.all(stats.median <= self.rule.noise
                                                                           + self.rule.firm_excess)):
            firm = True  # details all around the axis or cut in, on a surface that is otherwise symmetric
        passed = bool(np.all(margins > 0.0)) and (firm or not self.rule.judges(fold))
        return FoldTest(fold, float(angles_deg[worst]), float(stats.mean[worst]), float(stats.outside[worst]),
                        float(stats.exact.max()), float(margins[worst]), passed, float(stats.median[worst]),
                        float(stats.depth.max()), firm, evidence)

    def locate(self, line: Line, angles: NDArray[np.float64], which: str = "fine") -> Evidence:
        """Where the rotations about ``line`` by ``angles`` deviate: the least balanced of them
        (:mod:`pimech.symmetry.evidence`; the distances are the decision's own, remembered)."""
        rot, cen = line.rotations(angles)
        distances = self.oracle.deviations(rot, cen, which)
        samples = self.oracle.samples[which]
        found = []
        for r, c, d in zip(rot, cen, distances, strict=True):
            deviating = d > self.rule.distance
            outside = None
            if self.oracle.solid:
                moved = np.concatenate([move(samples, r[None], c[None])[0],
                                        move(samples, r.T[None], c[None])[0]])[deviating]
                outside = self.oracle.outside(moved)
            found.append(locate(samples, d, self.rule.distance, line, self.diameter, self.oracle.fine_spacing,
                                outside))
        return max(found, key=lambda e: (not e.detail_like(), e.balance))

    @staticmethod
    def _angles(fold: int | None) -> NDArray[np.float64]:
        """Degrees that decide ``fold``: every multiple up to a half turn, or the generic angles."""
        return np.array(thresholds.generic_angles_deg) if fold is None else np.arange(1, fold // 2 + 1) * 360.0 / fold

    def decide(self, line: Line, fold: int | None, which: str = "fine", basic: bool = False
               ) -> tuple[FoldTest, bool]:
        """Decision for ``fold`` (``None``: continuous) about ``line``: the
        recorded test and whether it is exact. ``basic``: the rotation by
        360°/N only (it must hold for the fold to hold; a cheap first look)."""
        angles_deg = self._angles(fold)[:1] if basic else self._angles(fold)
        stats = self.statistics(line, np.radians(angles_deg), which)
        exact = bool(np.all(self.rule.is_exact(stats)))
        evidence = None
        if fold is None and which == "fine" and not np.all(self.rule.firm(stats)) and \
                bool(np.all(self.rule.margin(stats, thresholds.under_claim_slack) > 0.0)):
            evidence = self.locate(line, np.radians(angles_deg), which)  # the statistics leave it open
        return self._record(fold, angles_deg, stats, evidence), exact

    def plausible(self, line: Line, fold: int | None, exact: bool = False) -> tuple[FoldTest, bool]:
        """Coarse check of every deciding angle within ``thresholds.coarse_slack``
        (and, with ``exact``, of exactness): a fold that fails here is not
        refined nor decided finely."""
        angles_deg = self._angles(fold)
        # Exactness needs exact distances (the dense sampling has a floor on curved parts).
        stats = self.statistics(line, np.radians(angles_deg), "coarse", exact=exact or None)
        ok = bool(np.all(self.rule.accepts(stats, fold, thresholds.coarse_slack)))
        if exact:
            ok = ok and bool(np.all(stats.exact <= self._coarse_exact_allowance()))
        if ok:
            # The coarse set is too small to see a feature's depth: a second
            # look at the basic rotation on the refinement set, nearly at the
            # limits, before paying for a full refinement.
            angles_deg = angles_deg[:1]
            stats = self.statistics(line, np.radians(angles_deg), "refine")
            ok = bool(np.all(self.rule.accepts(stats, fold, thresholds.screen_slack)))
        return self._record(fold, angles_deg, stats), ok

    def _exact_on_coarse(self, folds: list[int], lines: dict[int | None, Line]) -> list[int]:
        """The folds whose basic rotation is exact on the coarse sampling (exact distances)."""
        if not folds:
            return []
        rot = [lines[n].rotations(np.array([2 * np.pi / n])) for n in folds]
        stats = self.rule.statistics(self.oracle.deviations(np.concatenate([r for r, _ in rot]),
                                                            np.concatenate([c for _, c in rot]), "coarse", True))
        allowed = self._coarse_exact_allowance()
        return [n for n, e in zip(folds, stats.exact, strict=True) if e <= allowed]

    def _coarse_exact_allowance(self) -> float:
        # The exactness allowance on the coarse sampling, give or take a sample or two.
        return 2 * self.rule.exact_area + 1.5 / (2 * self.oracle.samples["coarse"].shape[0])

    def profile(self, line: Line) -> dict[str, list[float]]:
        """Coarse statistics at every grid angle and every 360°/N, for the report."""
        grid = np.arange(self.step_deg, 360.0 - 1e-9, self.step_deg)
        exact = 360.0 / np.arange(2, self.max_fold + 1)
        angles = np.unique(np.round(np.concatenate([grid, exact]), 9))
        stats = self.statistics(line, np.radians(angles), "profile")
        return {"angles_deg": angles.tolist(), "chamfer": stats.chamfer.tolist(),
                "mean": stats.mean.tolist(), "outside": stats.outside.tolist(),
                "margin": self.rule.margin(stats).tolist()}

    # ------------------------------------------------------------------- axes
    def axis(self, u: NDArray[np.float64], p: NDArray[np.float64], max_fold: int | None = None,
             with_profile: bool = True, pinned: bool = False) -> Verdict:
        """Test the line through ``p`` along ``u`` for every fold and for continuity (``pinned``: its
        direction is held, only its position refined, see :class:`~.lines.Line`)."""
        max_fold = min(max_fold or self.max_fold, self.max_fold)
        start = Line(u / np.linalg.norm(u), np.asarray(p, dtype=np.float64), pinned)
        folds = list(range(2, max_fold + 1))
        lines, fold_ok, continuous_ok = self._screen(start, folds, _quick())
        state = _AxisSearch(start, lines, [n for n in folds if fold_ok[n]])
        if continuous_ok and self._continuous(state):
            return self._verdict(state.accepted, state.tests, with_profile)
        self._folds(state)
        return self._verdict(state.accepted, state.tests, with_profile, start)

    def _continuous(self, state: _AxisSearch) -> bool:
        """The continuous test on the fully refined line; ``True`` where it holds exactly (nothing else
        to test). Where it holds up to details, only folds exact at every multiple remain candidates;
        where it holds, only not firmly, its mean is the rival a fold must fit clearly better."""
        line = state.shared = refine(self.oracle, state.lines[None],
                                     np.radians(np.array(thresholds.refine_angles_deg)), self.diameter)
        test, exact = self.decide(line, None)
        if test.passed:
            prof = self.profile(line)
            test = replace(test, passed=bool(np.all(np.asarray(prof["margin"]) > 1.0 - thresholds.coarse_slack)))
        state.tests.append(test)
        if test.passed:
            state.accepted.append((None, line, test, exact))
            if exact:
                return True
            # Continuous up to details: every rotation passes roughly (a
            # 12-gon passes 360°/13), so only a fold that is exact at every
            # multiple can be preferred — the details are then its structure.
            state.need_exact = True
            state.folds = self._exact_on_coarse(state.folds, state.lines)
        elif self.rule.judges(None) and test.margin > 0.0:
            # It holds, only not firmly: a fold is a group of its own only where it fits
            # clearly better (holes in pairs), not one that scan noise happened to pass.
            state.rival = test.mean
        return False

    def _folds(self, state: _AxisSearch) -> None:
        """Each screened fold, largest first, on its own line or the continuous one: screened again,
        refined and decided; the first exact one ends the search, and once one is accepted only its
        divisors can be preferred over it."""
        largest: int | None = None
        for n in sorted(state.folds, reverse=True):
            if largest is not None and largest % n:
                continue
            line = self._fold_line(state, n)
            if line is None:
                continue
            test, exact = self.decide(line, n)
            if state.rival is not None and test.passed and not fits_better(test.mean, state.rival,
                                                                           self.rule.distance):
                test = replace(test, passed=False)
            state.tests.append(test)
            if not test.passed or (state.need_exact and not exact):
                continue
            state.accepted.append((n, line, test, exact))
            if exact:
                break
            largest = largest or n

    def _fold_line(self, state: _AxisSearch, n: int) -> Line | None:
        """The refined line of fold ``n``, or ``None`` (its failed test recorded) where its screen or, on
        the shared continuous line, its basic rotation fails."""
        on_shared = state.shared is not None and n not in thresholds.own_line_folds
        if state.shared is not None and on_shared:
            state.lines[n] = state.shared
        elif n not in thresholds.own_line_folds:  # it shared the continuous line while screening
            state.lines[n] = refine(self.oracle, state.start, np.array([2 * np.pi / n]), self.diameter, **_quick())
        screened, plausible = self.plausible(state.lines[n], n, exact=state.need_exact)
        if plausible and state.rival is not None and not fits_better(
                screened.mean, state.rival * thresholds.coarse_slack, self.rule.distance):
            plausible = False  # not refined: even the screen's fit is no clearly better than the rival's
        if not plausible:
            state.tests.append(screened)
            return None
        if on_shared:  # its basic rotation first, on the refined line: only a fold that holds is refined
            test, _ = self.decide(state.lines[n], n, basic=True)
            if not test.passed:
                state.tests.append(test)
                return None
        return refine(self.oracle, state.lines[n], np.array([2 * np.pi / n]), self.diameter)

    def _screen(self, start: Line, folds: list[int], quick: dict[str, Any]
                ) -> tuple[dict[int | None, Line], dict[int, bool], bool]:
        """Every fold and the continuous test on quickly refined lines, at the coarse level, in one batch:
        ``(lines, fold passes, continuous passes)``."""
        generic = np.radians(np.array(thresholds.refine_angles_deg))
        lines: dict[int | None, Line] = {None: refine(self.oracle, start, generic, self.diameter, **quick)}
        for n in folds:
            lines[n] = (refine(self.oracle, start, np.array([2 * np.pi / n]), self.diameter, **quick)
                        if n in thresholds.own_line_folds else lines[None])
        rot = [lines[n].rotations(np.array([2 * np.pi / n])) for n in folds]
        rot.append(lines[None].rotations(np.radians(np.array(thresholds.generic_angles_deg))))
        rotations = np.concatenate([r for r, _ in rot])
        centres = np.concatenate([c for _, c in rot])
        # By shape alone: N ≥ 3 folds are screened on the continuous hypothesis's line, which a
        # shape without that symmetry fits only roughly; a colour boundary turns that misfit into a
        # band of full colour deviations. Each fold that passes meets its colour on its own line next
        # (:meth:`plausible`, then :meth:`decide`).
        coarse = self.rule.statistics(self.oracle.shape.deviations(rotations, centres, "coarse"))
        passes = self.rule.passes(coarse, thresholds.coarse_slack)
        firm = self.rule.firm(coarse, thresholds.firm_slack)
        kept = {n: bool(passes[i] and (firm[i] or not self.rule.judges(n))) for i, n in enumerate(folds)}
        # Where its details are decides a continuous symmetry's firmness, on the fine sampling only.
        return lines, kept, bool(np.all(passes[len(folds):]))

    def _verdict(self, accepted: list[tuple[int | None, Line, FoldTest, bool]], tests: list[FoldTest],
                 with_profile: bool, start: Line | None = None) -> Verdict:
        if not accepted:
            assert start is not None
            line = refine(self.oracle, start, np.array([np.pi]), self.diameter, which="coarse",
                          iterations=thresholds.quick_iterations)
            return Verdict(line, "none", None, False, tests, self.profile(line) if with_profile else {})
        hypotheses = [(np.inf if n is None else float(n), exact, test.mean) for n, _, test, exact in accepted]
        choice = (prefer_subgroup(hypotheses, self.rule.distance) if self.rule.prefer_exact
                  else max(range(len(hypotheses)), key=lambda i: hypotheses[i][0]))
        fold, line, _, exact = accepted[choice]
        kind = "continuous" if fold is None else "discrete"
        return Verdict(line, kind, fold, exact, tests, self.profile(line) if with_profile else {})

    def twofold(self, u: NDArray[np.float64], p: NDArray[np.float64], tested: list[Line] | None = None,
                same: float = 0.0) -> Verdict | None:
        """A 2-fold axis starting from ``u`` through ``p``, or ``None`` — also when
        the quickly refined line is one of ``tested`` (within ``same`` radians)."""
        half = np.array([np.pi])
        line = refine(self.oracle, Line(u / np.linalg.norm(u), p), half, self.diameter, which="coarse",
                      iterations=thresholds.quick_iterations)
        if tested and any(line.same_as(t, same, thresholds.same_axis_offset * self.diameter) for t in tested):
            return None
        if tested is not None:
            tested.append(line)
        coarse = self.statistics(line, half, "coarse")
        if not self.rule.accepts(coarse, 2, thresholds.coarse_slack)[0]:
            return None
        line = refine(self.oracle, line, half, self.diameter)
        test, exact = self.decide(line, 2)
        if not test.passed:
            return None
        return Verdict(line, "discrete", 2, exact, [test], self.profile(line))

    def flips(self, main: Line, fold: int | None) -> Verdict | None:
        """A 2-fold axis perpendicular to ``main`` and meeting it (``C_n → D_n``)."""
        e1, _ = perpendicular_basis(main.u)
        half = np.array([np.pi])
        if fold is None:  # continuous: any perpendicular direction will do
            starts = [Line(e1, main.p)]
        else:
            span = np.pi / fold
            phi = np.arange(thresholds.flip_samples) * span / thresholds.flip_samples
            dirs = axis_angle(main.u, phi) @ e1
            rot = np.stack([axis_angle(d, np.pi) for d in dirs])
            coarse = self.rule.statistics(self.oracle.deviations(rot, np.broadcast_to(main.p, (len(rot), 3)),
                                                                 "coarse"))
            score = coarse.mean
            # The two best local minima on the circle of flip directions.
            minima = np.flatnonzero((score <= np.roll(score, 1)) & (score <= np.roll(score, -1)))
            minima = minima[np.argsort(score[minima])][:2]
            starts = [Line(dirs[i], main.p) for i in minima]
        for start in starts:
            line = refine(self.oracle, start, half, self.diameter, which="coarse",
                          iterations=thresholds.quick_iterations, main=main)
            if not self.rule.accepts(self.statistics(line, half, "coarse"), 2, thresholds.coarse_slack)[0]:
                continue
            line = refine(self.oracle, line, half, self.diameter, main=main)
            test, exact = self.decide(line, 2)
            if test.passed:
                return Verdict(line, "discrete", 2, exact, [test], self.profile(line))
        return None

    def everything(self) -> bool:
        """Does every rotation about the centroid map the shape onto itself (a sphere)?"""
        from scipy.spatial.transform import Rotation

        probes = Rotation.random(3, random_state=np.random.default_rng(7)).as_matrix()
        centre = np.zeros((3, 3))
        coarse = self.rule.statistics(self.oracle.deviations(probes, centre, "coarse"))
        if not np.all(self.rule.accepts(coarse, None, thresholds.coarse_slack)):
            return False
        fine = self.rule.statistics(self.oracle.deviations(probes, centre, "fine"))
        return bool(np.all(self.rule.accepts(fine, None)))
