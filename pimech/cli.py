"""The ``pimech`` command.

Analysis flags are built from :mod:`pimech.options` (one place for every
option); pose commands run :func:`pimech.labels.convert`. Bad input prints one
line on stderr and exits with status 2; nothing ever prints a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from pathlib import Path
from typing import Any, Literal, NoReturn, get_origin

from . import poseio
from .bop import object_number
from .cache import CacheError, default_cache_url, open_cache
from .datasets.audit import VERDICT_TEXT, audit
from .datasets.bop_convert import convert_dataset
from .datasets.collection import analyze_collection, models_info
from .datasets.engine import open_engine
from .errors import OptionError, PimechError, PimechWarning, internal_error
from .files import write_atomic
from .io import FORMATS, load
from .labels import FRAMES, OPERATIONS, parse_reference
from .options import AnalysisOptions, option_fields
from .process import configure_process
from .report import analyze
from .symmetry.given import GivenSymmetries
from .tokens import SCOPES, Tokens, add_token, revoke_token
from .view import write_html
from .view.review import review_entry, write_review

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"pimech: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def flag_of(field: str) -> str:
    """The flag of a field the library names in an error (``detail_area`` -> ``--detail-area``)."""
    booleans = {f.name for f in option_fields() if f.kind is bool}
    return f"--no-{field.replace('_', '-')}" if field in booleans else "--" + field.replace("_", "-")


#: Fields that library errors name and that are this CLI's flags (analysis options come from their table).
FLAG_FIELDS = {"to", "frame", "reference", "input", "output", "scheduler", "obj_id", "split", "symmetries", "jobs"}


def _message(exc: PimechError) -> str:
    """An error as the CLI says it: fields become the flags that set them."""
    if exc.where in FLAG_FIELDS or exc.where in {f.name for f in option_fields()}:
        return f"{flag_of(exc.where)}: {exc.what}"
    return str(exc)


def add_option_flags(p: argparse.ArgumentParser) -> None:
    """One flag per analysis option; unset flags leave the option's own default."""
    for f in option_fields():
        flag = "--" + f.name.replace("_", "-")
        if f.kind is bool:
            p.add_argument(f"--no-{f.name.replace('_', '-')}", dest=f.name, action="store_false", default=None,
                           help=f"do not {f.spec.help}")
        elif f.spec.choices is not None:
            p.add_argument(flag, choices=list(f.spec.choices), default=None, help=f.spec.help)
        else:
            p.add_argument(flag, type=f.kind, default=None, metavar="X",
                           help=f"{f.spec.help} (default {f.default:g}, range {f.spec.describe_range()})")


def add_engine_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the models on a Dask cluster, e.g. tcp://host:8786")


def add_cache_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cache", default=None, metavar="URL",
                   help=f"report cache shared with the service: sqlite:///path or redis://host:port/db, "
                        f"or 'off' (default {default_cache_url()})")


def _cache(args: argparse.Namespace) -> Any:
    """The report cache of a command, or ``None``; an unusable default cache is a warning, not an error."""
    url = getattr(args, "cache", None)
    if url == "off":
        return None
    try:
        cache = open_cache(url or default_cache_url())
        cache.ping()
        return cache
    except CacheError as exc:
        if url:  # asked for explicitly: an error
            raise OptionError("--cache", str(exc)) from None
        sys.stderr.write(f"pimech: warning: working without a report cache ({exc})\n")
        return None


def _options(args: argparse.Namespace, model: str | None = None) -> AnalysisOptions:
    """The analysis options of a command; for one ``model``, with its entry of ``--symmetries``."""
    values = {f.name: getattr(args, f.name, None) for f in option_fields()}
    given = getattr(args, "symmetries", None)
    if given is not None and model:
        obj_id = args.obj_id if args.obj_id is not None else object_number(model)
        values["symmetries"] = GivenSymmetries.from_file(given, obj_id, Path(model).stem)
    return AnalysisOptions.from_kwargs(**values)


def _overrides(args: argparse.Namespace) -> dict[str, Any] | None:
    """A person's choices for a folder of models (``--symmetries``), by obj id or file stem."""
    return None if args.symmetries is None else GivenSymmetries.table_from_file(args.symmetries)


def add_review_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--symmetries", metavar="FILE",
                   help="symmetries a person chose (a models_info.json subset keyed by obj id, e.g. from "
                        "'pimech review'); the other models are detected")
    p.add_argument("--review-out", metavar="FILE",
                   help="write the models flagged for review, with their alternatives, as JSON")


def _report_failures(failures: list[tuple[str, str]]) -> None:
    for path, message in failures:
        sys.stderr.write(f"pimech: failed: {message if message.startswith(path) else f'{path}: {message}'}\n")


def _report_review(flagged: list[dict[str, Any]], review_out: str | None) -> None:
    """Say which models need review (a flag is not an error) and, on request, write the list."""
    if flagged:
        names = ", ".join(f"{Path(m['file']).name} ({m['group']}; or "
                          f"{', '.join(a['group'] for a in m['alternatives'])})" for m in flagged)
        sys.stderr.write(f"pimech: {len(flagged)} models need review: {names}\n")
    if review_out:
        _write_json(flagged, review_out)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pimech", description="Principal frames, symmetry groups and canonical pose "
                                                "labels of 3D models.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in (_add_analyze, _add_poses, _add_models_info, _add_bop, _add_review, _add_serve, _add_token):
        add(sub)
    return parser


def _add_analyze(sub: Any) -> None:
    a = sub.add_parser("analyze", help="principal frame and symmetry report of a model")
    a.add_argument("model", help=f"a model file ({', '.join(FORMATS)})")
    add_option_flags(a)
    a.add_argument("--json", action="store_true", help="print the JSON report (default: summary)")
    a.add_argument("--explain", action="store_true", help="print every symmetry decision with its margin")
    a.add_argument("--html", metavar="OUT.html", help="write the interactive report page (one file)")
    a.add_argument("--symmetries", metavar="FILE",
                   help="use these symmetries (BOP models_info.json: this model's entry by obj id or file "
                        "stem; or one entry) instead of detecting them")
    a.add_argument("--obj-id", type=int, default=None,
                   help="entry of --symmetries (default: from an obj_NNNNNN file name)")
    add_cache_flag(a)


def _add_poses(sub: Any) -> None:
    p = sub.add_parser("poses", help="convert pose labels")
    psub = p.add_subparsers(dest="operation", required=True, parser_class=_Parser)
    texts = {"to-principal": "model-frame poses into the PA frame",
             "to-original": "PA-frame poses back into the model frame",
             "canonicalize": "model-frame labels to canonical labels"}
    for name in OPERATIONS:
        q = psub.add_parser(name, help=texts[name])
        q.add_argument("model")
        q.add_argument("--input", required=True, help="pose records (.json: a list, scene_gt.json or "
                       "{\"poses\": [...]}), NPY rows (.npy) or a pose table (.parquet, .arrow, .feather, .arrows)")
        q.add_argument("--output", help="output file, in the input's format (default: stdout for JSON; other "
                                        "formats need one)")
        q.add_argument("--obj-id", type=int, default=None,
                       help="convert records of this obj_id (default: from obj_NNNNNN file name)")
        q.add_argument("--symmetries", metavar="FILE",
                       help="use these symmetries (BOP models_info.json, its entry for this model by obj id or "
                            "file stem, or one entry) instead of detecting them")
        add_option_flags(q)
        add_cache_flag(q)
        if name == "canonicalize":
            q.add_argument("--frame", choices=list(FRAMES), default=FRAMES[0],
                           help="express canonical labels in the PA frame (default) or the model frame")
            q.add_argument("--reference", metavar="R",
                           help="R_ref of the canonical labels: 9 numbers, row-major, comma-separated "
                                "(default identity; a JSON body's \"reference\" is read too)")


def _add_models_info(sub: Any) -> None:
    m = sub.add_parser("models-info", help="BOP models_info.json for a folder of models")
    m.add_argument("models_dir")
    m.add_argument("--output", help="output file (default: stdout)")
    add_option_flags(m)
    add_engine_flags(m)
    add_cache_flag(m)
    m.add_argument("--keep-going", action="store_true",
                   help="analyse the other models when one fails (list failures, exit 1)")
    add_review_flags(m)


#: ``bop convert --to`` names the labels each operation writes (the flag's words; the library
#: speaks operations).
LABELS = {"principal": "to-principal", "canonical": "canonicalize", "original": "to-original"}


def _add_bop(sub: Any) -> None:
    b = sub.add_parser("bop", help="whole BOP datasets")
    bsub = b.add_subparsers(dest="bop_command", required=True, parser_class=_Parser)
    c = bsub.add_parser("convert", help="convert every scene_gt.json of a BOP dataset")
    c.add_argument("dataset_dir")
    c.add_argument("output_dir")
    c.add_argument("--to", required=True, choices=[*LABELS, *OPERATIONS], metavar="LABELS",
                   help=f"the labels to write: {', '.join(LABELS)} (or the operation: {', '.join(OPERATIONS)})")
    c.add_argument("--frame", choices=list(FRAMES), default=None,
                   help="frame of canonical labels (default: model, usable with the dataset's models)")
    c.add_argument("--split", action="append", default=None, metavar="NAME",
                   help="a split folder to convert (repeatable; default: every split)")
    c.add_argument("--models", default=None, help="models folder (default: DATASET_DIR/models)")
    c.add_argument("--resume", action="store_true", help="skip scenes already converted from the same input")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    add_review_flags(c)
    add_option_flags(c)
    add_engine_flags(c)
    add_cache_flag(c)
    _add_audit(bsub)


def _add_audit(bsub: Any) -> None:
    a = bsub.add_parser("audit", help="re-measure every symmetry of a published models_info.json on its model")
    a.add_argument("dataset_dir", nargs="?", help="a BOP dataset (its models/ folder and models/models_info.json)")
    a.add_argument("--models-info", metavar="FILE", help="the published models_info.json (instead of a dataset)")
    a.add_argument("--models", metavar="DIR", help="its models folder (default: the folder of --models-info)")
    a.add_argument("--out", metavar="AUDIT.json", help="write the findings per obj id (default: stdout)")
    a.add_argument("--html", metavar="AUDIT.html", help="write the review page of the disagreements")
    a.add_argument("--strict", action="store_true", help="exit 1 when any object disagrees")
    add_option_flags(a)
    add_engine_flags(a)
    add_cache_flag(a)


def _add_review(sub: Any) -> None:
    r = sub.add_parser("review", help="one offline page of the models whose symmetry is a close call")
    r.add_argument("models", nargs="+", help="model files or folders of them")
    r.add_argument("--out", required=True, metavar="REVIEW.html", help="the page to write")
    r.add_argument("--all", action="store_true", help="every model, flagged first (default: the flagged ones)")
    add_option_flags(r)
    add_engine_flags(r)
    add_cache_flag(r)


def _add_serve(sub: Any) -> None:
    """``serve``'s flags, one per scalar setting of the service (its ``PIMECH_*`` variables)."""
    s = sub.add_parser("serve", help="run the HTTP service (flags override PIMECH_* variables)")
    for name, (kind, text) in _serve_settings().items():
        if kind is list:  # a list setting is a repeatable flag named in the singular
            s.add_argument("--" + name.removesuffix("s").replace("_", "-"), action="append", default=None,
                           dest=name, help=text)
        else:
            s.add_argument("--" + name.replace("_", "-"), type=kind, default=None, dest=name, help=text)


def _add_token(sub: Any) -> None:
    t = sub.add_parser("token", help="the service's access tokens (a tokens file holds their SHA-256 only)")
    tsub = t.add_subparsers(dest="token_command", required=True, parser_class=_Parser)
    new = tsub.add_parser("new", help="make a token, print it once, append its line to the tokens file")
    new.add_argument("--scope", required=True, choices=SCOPES, help="read, or write (which includes read)")
    new.add_argument("--name", required=True, help="who holds it (one word; shown in logs and listings)")
    listing = tsub.add_parser("list", help="the names and scopes in a tokens file")
    revoke = tsub.add_parser("revoke", help="remove a token from the tokens file (a running service: SIGHUP)")
    revoke.add_argument("--name", required=True)
    for p in (new, listing, revoke):
        p.add_argument("--tokens-file", default=os.environ.get("PIMECH_TOKENS_FILE"), metavar="FILE",
                       required="PIMECH_TOKENS_FILE" not in os.environ,
                       help="the tokens file (default: PIMECH_TOKENS_FILE)")


def _serve_settings() -> dict[str, tuple[type, str]]:
    """The service's scalar settings: their types and one line each of what it sets, its default
    and its variable (none without the service extra)."""
    try:
        from pimech_service.core.config import Settings
    except ImportError:  # `pimech serve` then says the extra is missing
        return {}
    out: dict[str, tuple[type, str]] = {}
    for name, field in Settings.model_fields.items():
        annotation = field.annotation
        kinds = [k for k in (annotation, *getattr(annotation, "__args__", ())) if k in (int, float, str)]
        if get_origin(annotation) is Literal:  # a choice among words: the settings check it
            kinds = [str]
        if getattr(annotation, "__origin__", None) is list:
            out[name] = (list, f"{field.description} (PIMECH_{name.upper()})")
        elif kinds:
            default = field.get_default(call_default_factory=True)
            shown = "none" if default is None else f"{default:g}" if isinstance(default, float) else default
            out[name] = (kinds[0], f"{field.description} (default {shown}; PIMECH_{name.upper()})")
    return out


def _write_bytes(data: bytes | bytearray, output: str | None) -> None:
    if output:
        try:
            write_atomic(Path(output), data)
        except OSError as exc:
            raise PimechError(output, f"cannot write file ({exc.strerror or exc})") from None
    else:
        sys.stdout.buffer.write(data)
        sys.stdout.flush()


def _write_json(data: Any, output: str | None) -> None:
    _write_bytes((json.dumps(data, indent=2) + "\n").encode(), output)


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
        lines.append(f"symmetry   {sym['group']} (order {order}, {sym['source']})")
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
           f"most {100 * rule.get('firm_area', 0.0):.3g} % outside and {rule.get('firm_depth', 0.0):.4g} deep",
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
        out.append(f"  alternative {alt['group']}: {alt['reason']} (margin {alt['margin']:.2f})")
    return "\n".join(out)


def _warn_given(report: Any) -> None:
    sym = report.symmetry
    for g in (sym.given if sym is not None else []):
        if not g["holds"]:
            sys.stderr.write(f"pimech: warning: {g['element']} does not hold within the tolerance "
                             f"({100 * g['outside']:.1f} % of the surface outside, mean "
                             f"{g['mean']:.4g}, margin {g['margin']:.2f})\n")


def _cmd_analyze(args: argparse.Namespace) -> None:
    if args.obj_id is not None and args.symmetries is None:
        raise OptionError("--obj-id", "selects an entry of --symmetries; give --symmetries FILE too")
    report = analyze(args.model, options=_options(args, args.model), cache=_cache(args))
    _warn_given(report)
    if args.html:
        write_html(report, args.html)
    if args.json:
        _write_json(report.to_dict(), None)
    else:
        sys.stdout.write(_summary(report) + "\n")
    if args.explain:
        sys.stdout.write(explain(report) + "\n")


def _cmd_poses(args: argparse.Namespace) -> None:
    """read → :func:`pimech.poseio.convert_table` → write, in the input's format (or the output's,
    within the same family: a Parquet table may be written as an Arrow file)."""
    obj_id = args.obj_id if args.obj_id is not None else object_number(args.model)
    source = poseio.format_of_path(args.input)
    target = poseio.format_of_path(args.output, "output") if args.output else source
    if target.family != source.family:
        raise OptionError("output", f"a {source.name} input is written as {source.family}: give an output ending "
                                    f"in {', '.join(_suffixes(source.family))}")
    if target.family != "records" and not args.output:
        raise OptionError("output", f"a {source.name} table is written to a file: give one ending in "
                                    f"{', '.join(_suffixes(source.family))}")
    table = poseio.read_path(args.input)
    rows = poseio.select(table, obj_id)  # before the analysis: a wrong object id costs nothing
    report = analyze(args.model, options=_options(args, args.model), cache=_cache(args))
    update = poseio.convert_table(table, report, args.operation, rows=rows,
                                  frame=getattr(args, "frame", FRAMES[0]), reference=_reference(args))
    _write_bytes(poseio.write_as(table, update, target, pretty=True), args.output)


def _reference(args: argparse.Namespace) -> Any:
    text = getattr(args, "reference", None)
    return None if text is None else parse_reference(text)


def _suffixes(family: str) -> list[str]:
    return [s for f in poseio.POSE_FORMATS.values() if f.family == family for s in f.suffixes]


def _cmd_models_info(args: argparse.Namespace) -> None:
    engine = open_engine(args.jobs, args.scheduler)
    try:
        info, result = models_info(args.models_dir, _options(args), engine=engine, cache=_cache(args),
                                   keep_going=args.keep_going, progress=True, overrides=_overrides(args))
    finally:
        engine.close()
    _write_json(info, args.output)
    _report_review(result.flagged(), args.review_out)
    _report_failures(result.failures)
    if result.failures:
        raise _Failed(f"{len(result.failures)} of {len(result.failures) + len(result.reports)} models failed")


def _audit_inputs(args: argparse.Namespace) -> tuple[Path, Path]:
    """``(models_info.json, models folder)`` of ``bop audit``."""
    if (args.dataset_dir is None) == (args.models_info is None):
        raise OptionError("bop audit", "give a DATASET_DIR or --models-info FILE (one of them)")
    if args.dataset_dir is not None:
        if args.models is not None:
            raise OptionError("--models", "goes with --models-info, not with a DATASET_DIR")
        models = Path(args.dataset_dir) / "models"
        return models / "models_info.json", models
    info = Path(args.models_info)
    return info, Path(args.models) if args.models else info.parent


def _cmd_audit(args: argparse.Namespace) -> None:
    info, models = _audit_inputs(args)
    engine = open_engine(args.jobs, args.scheduler)
    try:
        found = audit(info, models, _options(args), engine, _cache(args), progress=True)
    finally:
        engine.close()
    _report_failures(found.failures)
    _write_json(found.to_dict(), args.out)
    if args.html:
        entries = []
        for f in found.disagreements():
            entry = review_entry(found.reports[f["obj_id"]], load(f["file"]), f["file"],
                                 published=(f["published"], f["published_symmetries"]))
            entry["reason"] = f"{VERDICT_TEXT[f['verdict']]} (published {f['published']}); {entry['reason']}"
            entries.append(entry)
        write_review(entries, args.html, f"audit: {len(entries)} of {len(found.findings)} objects disagree with "
                                         f"{info.name}; choose a group for each, then save the choices")
    sys.stderr.write(f"pimech: {found.line()}\n")
    if found.failures:
        raise _Failed(f"{len(found.failures)} models failed")
    if args.strict and found.disagreements():
        raise _Failed(f"{len(found.disagreements())} objects disagree with the published annotation")


def _cmd_bop(args: argparse.Namespace) -> None:
    if args.bop_command == "audit":
        _cmd_audit(args)
        return
    operation = LABELS.get(args.to, args.to)
    summary = convert_dataset(Path(args.dataset_dir), Path(args.output_dir), operation, args.frame, args.split,
                              Path(args.models) if args.models else None, _options(args), args.jobs,
                              args.scheduler, _cache(args), args.resume, progress=not args.quiet,
                              overrides=_overrides(args))
    for failure in summary.failures:
        sys.stderr.write(f"pimech: failed: {failure}\n")
    sys.stdout.write(summary.line() + "\n")
    _report_review(summary.flagged, args.review_out)
    if summary.failures:
        raise _Failed(f"{len(summary.failures)} failures")


def _model_paths(items: list[str]) -> list[Path]:
    """Model files named, and the model files of folders named (sorted), each once."""
    out: list[Path] = []
    for item in map(Path, items):
        if item.is_dir():
            out += sorted(p for p in item.iterdir() if p.is_file() and p.suffix.lower().lstrip(".") in FORMATS)
        elif item.exists():
            out.append(item)
        else:
            raise OptionError(str(item), "no such file or folder")
    unique = list(dict.fromkeys(out))
    if not unique:
        raise OptionError(items[0], "holds no model files")
    return unique


def _cmd_review(args: argparse.Namespace) -> None:
    paths = _model_paths(args.models)
    engine = open_engine(args.jobs, args.scheduler)
    try:
        result = analyze_collection(list(enumerate(paths)), _options(args), engine, _cache(args), keep_going=True,
                                    progress=True)
    finally:
        engine.close()
    _report_failures(result.failures)
    flagged = {m["obj_id"] for m in result.flagged()}  # the index into paths, here
    shown = [(paths[i], r) for i, r in sorted(result.reports.items()) if args.all or i in flagged]
    write_review([review_entry(r, load(path), path) for path, r in shown], args.out)
    sys.stdout.write(f"{len(flagged)} of {len(result.reports)} models flagged for review; {len(shown)} on "
                     f"{args.out}\n")
    if result.failures:
        raise _Failed(f"{len(result.failures)} of {len(paths)} models failed")


class _Failed(Exception):
    """Some items of a batch failed (listed already): exit status 1."""


def _cmd_serve(args: argparse.Namespace) -> None:
    try:
        from pimech_service.server import serve
    except ImportError as exc:
        raise PimechError("serve", f"the service extra is not installed ({exc.name}); "
                          "pip install 'pimech[service]'") from None
    serve(**{name: getattr(args, name) for name in _serve_settings() if getattr(args, name) is not None})


def _cmd_token(args: argparse.Namespace) -> None:
    if args.token_command == "new":
        token = add_token(args.tokens_file, args.scope, args.name)
        sys.stdout.write(token + "\n")
        sys.stderr.write(f"pimech: token {args.name!r} ({args.scope}) added to {args.tokens_file}; it is shown "
                         "this once; a running service reads it on SIGHUP\n")
    elif args.token_command == "list":
        for entry in Tokens.read(args.tokens_file).entries:
            sys.stdout.write(f"{entry.scope}\t{entry.name}\n")
    else:
        entry = revoke_token(args.tokens_file, args.name)
        sys.stderr.write(f"pimech: token {entry.name!r} removed from {args.tokens_file}; a running service "
                         "drops it on SIGHUP\n")


HANDLERS = {"analyze": _cmd_analyze, "poses": _cmd_poses, "models-info": _cmd_models_info, "review": _cmd_review,
            "bop": _cmd_bop, "serve": _cmd_serve, "token": _cmd_token}


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    """A :class:`~pimech.errors.PimechWarning` is one ``pimech: warning:`` line; others as Python shows them."""
    if issubclass(category, PimechWarning):
        sys.stderr.write(f"pimech: warning: {message}\n")
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def main(argv: list[str] | None = None) -> int:
    configure_process()
    args = _parser().parse_args(argv)
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    try:
        HANDLERS[args.command](args)
    except PimechError as exc:
        sys.stderr.write(f"pimech: {_message(exc)}\n")
        return EXIT_BAD_INPUT
    except _Failed as exc:
        sys.stderr.write(f"pimech: {exc}\n")
        return EXIT_FAILED
    except KeyboardInterrupt:
        sys.stderr.write("pimech: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    except MemoryError:
        sys.stderr.write("pimech: out of memory\n")
        return EXIT_FAILED
    except RecursionError:
        sys.stderr.write("pimech: input is nested too deeply\n")
        return EXIT_BAD_INPUT
    except Exception as exc:  # a bug of ours: still one line, never a traceback
        sys.stderr.write(f"pimech: {internal_error(exc)}\n")
        return EXIT_FAILED
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
