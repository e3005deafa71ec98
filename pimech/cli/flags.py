"""Every command's flags, built from light tables only (no numpy, no pydantic):
the analysis flags from :mod:`pimech.option_table`, the formats from
:mod:`pimech.formats`, the operations from :mod:`pimech.operations`, the
service's flags from its settings table; and the flag that sets a field a
library error names."""

from __future__ import annotations

import argparse
import os
from typing import Any

from pimech_service.core.setting_table import SETTINGS

from ..cache import default_cache_url
from ..error_table import ERRORS, PROTOCOLS, SYMMETRY_SOURCES, VSD_DELTA
from ..errors import PimechError
from ..formats import FORMATS
from ..operations import FRAMES, OPERATIONS
from ..option_table import option_fields
from ..process import MAIN_PROCESS_MB, machine_memory_mb
from ..tokens import SCOPES
from . import Parser


def flag_of(field: str) -> str:
    """The flag of a field the library names in an error (``detail_area`` -> ``--detail-area``)."""
    booleans = {f.name for f in option_fields() if f.kind is bool}
    return f"--no-{field.replace('_', '-')}" if field in booleans else "--" + field.replace("_", "-")


#: Fields that library errors name and that are this CLI's flags (analysis options come from their table).
FLAG_FIELDS = {"to", "frame", "reference", "input", "output", "scheduler", "obj_id", "split", "symmetries", "jobs",
               "max_memory_mb"}


def error_message(exc: PimechError) -> str:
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
                   help="run the work on a Dask cluster, e.g. tcp://host:8786")


def add_cache_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cache", default=None, metavar="URL",
                   help=f"report cache shared with the service: sqlite:///path or redis://host:port/db, "
                        f"or 'off' (default {default_cache_url()})")


def add_memory_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--max-memory-mb", type=float, default=None, metavar="MB",
                   help=f"hold each process of this command (its local workers too) to MB of memory, enforced by "
                        f"the operating system; a model that needs more is one line and exit 2 (default: each "
                        f"local process's share of the machine's {machine_memory_mb()} MB less {MAIN_PROCESS_MB})")


def add_collection_flags(p: argparse.ArgumentParser) -> None:
    """What every command over many models takes: the analysis options, where they run, the cache, the
    memory ceiling."""
    add_option_flags(p)
    add_engine_flags(p)
    add_cache_flag(p)
    add_memory_flag(p)


def add_review_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--symmetries", metavar="FILE",
                   help="symmetries a person chose (a models_info.json subset keyed by obj id, e.g. from "
                        "'pimech review'); the other models are detected")
    p.add_argument("--review-out", metavar="FILE",
                   help="write the models flagged for review, with their alternatives, as JSON")


def add_analyze(sub: Any, name: str, text: str) -> None:
    a = sub.add_parser(name, help=text)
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
    add_memory_flag(a)


def add_poses(sub: Any, name: str, text: str) -> None:
    p = sub.add_parser(name, help=text)
    psub = p.add_subparsers(dest="operation", required=True, parser_class=Parser)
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
        add_memory_flag(q)
        if name == "canonicalize":
            q.add_argument("--frame", choices=list(FRAMES), default=FRAMES[0],
                           help="express canonical labels in the PA frame (default) or the model frame")
            q.add_argument("--reference", metavar="R",
                           help="R_ref of the canonical labels: 9 numbers, row-major, comma-separated "
                                "(default identity; a JSON body's \"reference\" is read too)")


def add_models_info(sub: Any, name: str, text: str) -> None:
    m = sub.add_parser(name, help=text)
    m.add_argument("models_dir")
    m.add_argument("--output", help="output file (default: stdout)")
    add_collection_flags(m)
    m.add_argument("--keep-going", action="store_true",
                   help="analyse the other models when one fails (list failures, exit 1)")
    add_review_flags(m)


#: ``bop convert --to`` names the labels each operation writes (the flag's words; the library
#: speaks operations).
LABELS = {"principal": "to-principal", "canonical": "canonicalize", "original": "to-original"}


def add_bop(sub: Any, name: str, text: str) -> None:
    b = sub.add_parser(name, help=text)
    bsub = b.add_subparsers(dest="bop_command", required=True, parser_class=Parser)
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
    add_collection_flags(c)
    add_audit(bsub)
    add_eval(bsub)


def add_audit(bsub: Any) -> None:
    a = bsub.add_parser("audit", help="re-measure every symmetry of a published models_info.json on its model")
    a.add_argument("dataset_dir", nargs="?", help="a BOP dataset (its models/ folder and models/models_info.json)")
    a.add_argument("--models-info", metavar="FILE", help="the published models_info.json (instead of a dataset)")
    a.add_argument("--models", metavar="DIR", help="its models folder (default: the folder of --models-info)")
    a.add_argument("--out", metavar="AUDIT.json", help="write the findings per obj id (default: stdout)")
    a.add_argument("--html", metavar="AUDIT.html", help="write the review page of the disagreements")
    a.add_argument("--strict", action="store_true", help="exit 1 when any object disagrees")
    add_collection_flags(a)


def add_eval(bsub: Any) -> None:
    e = bsub.add_parser("eval", help="score BOP results files on a BOP dataset as bop_toolkit does: BOP19's 6D "
                                     "localisation (VSD, MSSD, MSPD) or BOP 2024/2025's 6D detection (mAP)")
    e.add_argument("paths", nargs="+", metavar="PATH",
                   help="one or more results files (scene_id,im_id,obj_id,score,R,t,time), then the dataset")
    e.add_argument("--split", default="test", help="the split folder of the ground truths (default: test)")
    e.add_argument("--out", metavar="SCORES.json", help="write the scores per results file (default: stdout)")
    e.add_argument("--protocol", choices=list(PROTOCOLS), default=None,
                   help="; ".join(f"{p.name}: {p.description}" for p in PROTOCOLS.values())
                        + " (default: bop24 where the dataset holds only its targets file, else bop19)")
    e.add_argument("--errors", default=None, metavar="NAMES",
                   help=f"bop19: comma-separated errors to score: {', '.join(ERRORS)} (default: all)")
    e.add_argument("--symmetries", default=SYMMETRY_SOURCES[0], metavar="SOURCE",
                   help="models_info (the dataset's), detected (pimech's analysis of each model, cached), "
                        "or a models_info.json-like FILE")
    e.add_argument("--discretize", type=float, default=None, metavar="STEP",
                   help="sample continuous symmetries as bop_toolkit does (its max_sym_disc_step, e.g. 0.01) "
                        "instead of minimising over the angle exactly")
    e.add_argument("--visib-gt-min", type=float, default=None, metavar="FRACTION",
                   help="least visible fraction of a ground truth that counts (default: the protocol's, "
                        + ", ".join(f"{p.name} {p.visib_gt_min:g}" for p in PROTOCOLS.values())
                        + "; negative: each target's inst_count most visible)")
    e.add_argument("--vsd-delta", type=float, default=VSD_DELTA, metavar="MM",
                   help=f"VSD's tolerance of the visibility test (default: {VSD_DELTA:g} mm; BOP uses 5 for ITODD)")
    e.add_argument("--errors-table", metavar="ERRORS.parquet",
                   help="write every (estimate, ground truth) pair's errors as Parquet")
    add_engine_flags(e)
    add_cache_flag(e)
    add_memory_flag(e)


def add_review(sub: Any, name: str, text: str) -> None:
    r = sub.add_parser(name, help=text)
    r.add_argument("models", nargs="+", help="model files or folders of them")
    r.add_argument("--out", required=True, metavar="REVIEW.html", help="the page to write")
    r.add_argument("--all", action="store_true", help="every model, flagged first (default: the flagged ones)")
    add_collection_flags(r)


def add_serve(sub: Any, name: str, text: str) -> None:
    """``serve``'s flags, one per scalar setting of the service (its ``PIMECH_*`` variables)."""
    s = sub.add_parser(name, help=text)
    for name, (kind, text) in serve_settings().items():
        if kind is list:  # a list setting is a repeatable flag named in the singular
            s.add_argument("--" + name.removesuffix("s").replace("_", "-"), action="append", default=None,
                           dest=name, help=text)
        else:
            s.add_argument("--" + name.replace("_", "-"), type=kind, default=None, dest=name, help=text)


def add_token(sub: Any, name: str, text: str) -> None:
    t = sub.add_parser(name, help=text)
    tsub = t.add_subparsers(dest="token_command", required=True, parser_class=Parser)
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


def serve_settings() -> dict[str, tuple[type, str]]:
    """The service's settings: each one's flag type and its line of help, with its default and
    its variable (from the light table: no pydantic is loaded to list them)."""
    out: dict[str, tuple[type, str]] = {}
    for setting in SETTINGS:
        variable = f"PIMECH_{setting.name.upper()}"
        if setting.kind is list:
            out[setting.name] = (list, f"{setting.description} ({variable})")
            continue
        default = setting.machine_default()
        shown = setting.derived if setting.derived and default is None else "none" if default is None else \
            f"{default:g}" if isinstance(default, float) else default
        out[setting.name] = (setting.kind, f"{setting.description} (default {shown}; {variable})")
    return out
