"""The ``pimech`` command (SPEC.md §3).

Bad input prints one line on stderr and exits with status 2; nothing else
ever prints a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, NoReturn

from .errors import PimechError

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"pimech: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def _add_analysis_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--inertia", choices=["surface", "volume", "vertices", "points"],
                   help="mass model (default: surface for meshes, points for clouds)")
    p.add_argument("--tolerance", type=float, default=None,
                   help="symmetry tolerance in units of the diameter (default 0.025)")
    p.add_argument("--angle-step", type=float, default=5.0, dest="angle_step_deg",
                   help="grid step of the per-axis angle profile, degrees (default 5)")
    p.add_argument("--no-symmetry", action="store_true", help="skip symmetry detection")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pimech", description=__doc__.splitlines()[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    a = sub.add_parser("analyze", help="principal frame and symmetry report of a model")
    a.add_argument("model")
    _add_analysis_options(a)
    a.add_argument("--json", action="store_true", help="print the JSON report (default: summary)")

    p = sub.add_parser("poses", help="convert pose labels")
    psub = p.add_subparsers(dest="poses_command", required=True, parser_class=_Parser)
    for name, text in (("to-principal", "model-frame poses into the PA frame"),
                       ("to-original", "PA-frame poses back into the model frame"),
                       ("canonicalize", "model-frame labels to canonical labels")):
        q = psub.add_parser(name, help=text)
        q.add_argument("model")
        q.add_argument("--input", required=True, help="POSES.json or scene_gt.json")
        q.add_argument("--output", help="output file (default: stdout)")
        q.add_argument("--obj-id", type=int, default=None,
                       help="convert records of this obj_id (default: from obj_NNNNNN file name)")
        _add_analysis_options(q)
        if name == "canonicalize":
            q.add_argument("--frame", choices=["principal", "model"], default="principal",
                           help="express canonical labels in the PA frame (default) or model frame")

    m = sub.add_parser("models-info", help="BOP models_info.json for a folder of models")
    m.add_argument("models_dir")
    m.add_argument("--output", help="output file (default: stdout)")
    _add_analysis_options(m)

    s = sub.add_parser("serve", help="run the HTTP service")
    s.add_argument("--host", default=None)
    s.add_argument("--port", type=int, default=None)
    s.add_argument("--cache", default=None, help="sqlite:///path or redis://host:port/db")
    s.add_argument("--max-upload-mb", type=float, default=None)
    s.add_argument("--max-poses", type=int, default=None)
    s.add_argument("--workers", type=int, default=None, help="analysis worker processes")
    return parser


def _analysis_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "inertia": args.inertia,
        "symmetry": not args.no_symmetry,
        "tolerance": args.tolerance,
        "angle_step_deg": args.angle_step_deg,
    }


def _write_json(data: Any, output: str | None) -> None:
    text = json.dumps(data, indent=2)
    if output:
        try:
            Path(output).write_text(text + "\n", encoding="utf-8")
        except OSError as exc:
            raise PimechError(output, f"cannot write file ({exc.strerror or exc})") from None
    else:
        sys.stdout.write(text + "\n")


def _summary(report: Any) -> str:
    d = report.to_dict()
    lines = [
        f"object_id  {d['object_id']}",
        f"kind       {d['kind']} ({d['n_vertices']} vertices, {d['n_faces']} faces)",
        f"inertia    {d['inertia']}",
        f"centroid   {' '.join(f'{x:.6g}' for x in d['centroid'])}",
        f"moments    {' '.join(f'{x:.6g}' for x in d['principal_moments'])}",
        f"diameter   {d['diameter']:.6g}",
    ]
    if "symmetry" in d:
        sym = d["symmetry"]
        order = "infinite" if sym["order"] is None else sym["order"]
        lines.append(f"symmetry   {sym['group']} (order {order})")
    return "\n".join(lines)


def _cmd_analyze(args: argparse.Namespace) -> None:
    from .report import analyze

    report = analyze(args.model, **_analysis_kwargs(args))
    if args.json:
        _write_json(report.to_dict(), None)
    else:
        sys.stdout.write(_summary(report) + "\n")


def _cmd_poses(args: argparse.Namespace) -> None:
    from .posefile import object_number, read_pose_document
    from .report import analyze

    obj_id = args.obj_id if args.obj_id is not None else object_number(args.model)
    document = read_pose_document(args.input, obj_id)
    rotations, translations = document.arrays()
    where = f"{args.input}: poses"
    report = analyze(args.model, **_analysis_kwargs(args))
    extra = None
    try:
        if args.poses_command == "to-principal":
            r, t = report.to_principal(rotations, translations)
        elif args.poses_command == "to-original":
            r, t = report.to_original(rotations, translations)
        else:
            r, t, extra = report.canonicalize_labels(rotations, translations, frame=args.frame)
    except PimechError as exc:
        raise PimechError(f"{where}{exc.where[len('poses'):]}" if exc.where.startswith("poses")
                          else exc.where, exc.what) from None
    _write_json(document.updated(r, t, extra), args.output)


def _cmd_models_info(args: argparse.Namespace) -> None:
    from .bop import models_info

    _write_json(models_info(args.models_dir, progress=True, **_analysis_kwargs(args)), args.output)


def _cmd_serve(args: argparse.Namespace) -> None:
    try:
        from service.main import serve
    except ImportError as exc:
        raise PimechError("serve", f"the service extra is not installed ({exc.name}); "
                          "pip install 'pimech[service]'") from None
    serve(host=args.host, port=args.port, cache=args.cache, max_upload_mb=args.max_upload_mb,
          max_poses=args.max_poses, workers=args.workers)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    handlers = {"analyze": _cmd_analyze, "poses": _cmd_poses,
                "models-info": _cmd_models_info, "serve": _cmd_serve}
    try:
        handlers[args.command](args)
    except PimechError as exc:
        sys.stderr.write(f"pimech: {exc}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("pimech: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    except MemoryError:
        sys.stderr.write("pimech: out of memory\n")
        return 1
    except Exception as exc:  # a bug of ours: still one line, never a traceback
        sys.stderr.write(f"pimech: internal error ({type(exc).__name__}: {exc})\n")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
