"""``pimech analyze``: one model's report, its summary, its decisions, its page."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..analysis import analyze
from ..errors import OptionError
from ..view import write_html
from .common import cache_of, options_of, write_json


def _summary(report: Any) -> str:
    d = report.to_dict()
    lines = [
        f"object_id  {d['object_id']}",
        f"kind       {d['kind']} ({d['n_vertices']} vertices, {d['n_faces']} faces)",
        f"inertia    {d['inertia']}",
        f"centroid   {' '.join(f'{x:.6g}' for x in d['centroid'])}",
        f"origin     {' '.join(f'{x:.6g}' for x in d['origin'])}",
        f"moments    {' '.join(f'{x:.6g}' for x in d['principal_moments'])}",
        f"diameter   {d['diameter']:.6g}",
    ]
    if "symmetry" in d:
        sym = d["symmetry"]
        order = "infinite" if sym["order"] is None else sym["order"]
        lines.append(f"symmetry   {sym['group']} (order {order}, {sym['source']}, {sym['convention']} convention)")
        if sym.get("review"):
            offered = ", ".join(a["group"] for a in sym["alternatives"])
            lines.append(f"review     yes: a close call; also consider {offered}")
        if sym.get("reason"):
            lines.append(f"reason     {sym['reason']}")
    return "\n".join(lines)


def explain(report: Any) -> str:
    """Every symmetry decision as a table: axis, fold, statistics, limits, margin."""
    sym = report.require_symmetry()
    rule = sym.rule
    d = report.diameter
    out = [f"decision rule: a rotated copy within {rule['distance']:.4g} ({100 * rule['tolerance']:.3g} % of the "
           f"diameter) of the surface on all but {100 * rule['detail_area']:.3g} % of it, mean within "
           f"{rule['mean_limit']:.4g}, details at most {rule.get('depth_limit', 0.0):.4g} deep; exact: at most "
           f"{100 * rule['exact_area']:.2g} % beyond {rule['exact_distance']:.4g}; firm (no judgement call): at "
           f"most {100 * rule.get('firm_area', 0.0):.3g} % outside and {rule.get('firm_depth', 0.0):.4g} deep"
           + (f"; appearance convention: a copy must land on its own colour too (ΔE tolerance "
              f"{rule['colour_tolerance']:.3g}, the model's colour noise ΔE {rule['colour_noise']:.2g})"
              if "colour_tolerance" in rule else ""),
           f"{'axis (model frame)':>26}  {'found':>9}  {'tested':>10} {'angle':>7} {'outside':>8} "
           f"{'mean %D':>8} {'depth %D':>8} {'margin':>7}  verdict"]
    for axis in sym.axes:
        direction = report.rotation @ axis.axis
        found = {"continuous": "inf", "discrete": f"{axis.fold}-fold", "none": "none"}[axis.kind]
        head = f"[{direction[0]:7.3f} {direction[1]:7.3f} {direction[2]:7.3f}]"
        tests = axis.folds or []
        if not tests:
            out.append(f"{head:>26}  {found:>9}  (screened out on the coarse sampling)")
        for i, t in enumerate(tests):
            tested = "continuous" if t.fold is None else f"{t.fold}-fold"
            verdict = ("holds" if t.firm else "holds up to a judgement") if t.passed else (
                "fails narrowly" if t.margin > -rule.get("close_margin", 0.0) else "fails")
            out.append(f"{head if i == 0 else '':>26}  {found if i == 0 else '':>9}  {tested:>10} "
                       f"{t.angle_deg:6.1f}° {100 * t.outside:7.2f}% {100 * t.mean / d:8.3f} "
                       f"{100 * t.depth / d:8.2f} {t.margin:7.2f}  {verdict}")
    out.append(f"decision: {sym.name}{' (flagged for review)' if sym.review else ''}: {sym.reason}")
    for alt in sym.alternatives:
        margin = "" if alt["margin"] is None else f" (margin {alt['margin']:.2f})"
        out.append(f"  alternative {alt['group']}: {alt['reason']}{margin}")
    return "\n".join(out)


def _warn_given(report: Any) -> None:
    sym = report.symmetry
    for g in (sym.given if sym is not None else []):
        if not g["holds"]:
            sys.stderr.write(f"pimech: warning: {g['element']} does not hold within the tolerance "
                             f"({100 * g['outside']:.1f} % of the surface outside, mean "
                             f"{g['mean']:.4g}, margin {g['margin']:.2f})\n")


def run(args: argparse.Namespace) -> None:
    if args.obj_id is not None and args.symmetries is None:
        raise OptionError("--obj-id", "selects an entry of --symmetries; give --symmetries FILE too")
    report = analyze(args.model, options=options_of(args, args.model), cache=cache_of(args))
    _warn_given(report)
    if args.html:
        write_html(report, args.html)
    if args.json:
        write_json(report.to_dict(), None)
    else:
        sys.stdout.write(_summary(report) + "\n")
    if args.explain:
        sys.stdout.write(explain(report) + "\n")
