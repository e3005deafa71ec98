"""The ``pimech`` command.

Each command runs in a module of its own (:data:`COMMANDS`), loaded once the
command is known, and only that command's flags are built
(:mod:`pimech.cli.flags`): ``pimech --help`` or ``pimech token`` never load
what an analysis needs. Bad input prints one line on stderr and exits with
status 2; nothing ever prints a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Callable
from typing import Any, NoReturn

from ..errors import OptionError, PimechError, PimechWarning, internal_error
from ..process import configure_process, default_ceiling_mb, limit_memory

#: Exit statuses: bad input (one line on stderr), and a batch with failed items.
EXIT_BAD_INPUT = 2
EXIT_FAILED = 1


#: Each command: its line in ``pimech --help``, the function of :mod:`pimech.cli.flags` that builds
#: its flags, and the module and function that run it. Both modules load only for the command
#: given: listing the commands loads neither, a command's ``--help`` loads its flags alone.
COMMANDS: dict[str, tuple[str, str, str, str]] = {
    "analyze": ("principal frame and symmetry report of a model", "add_analyze", "analyze", "run"),
    "poses": ("convert pose labels", "add_poses", "poses", "run"),
    "models-info": ("BOP models_info.json for a folder of models", "add_models_info", "models_info", "run"),
    "bop": ("whole BOP datasets", "add_bop", "bop", "run"),
    "review": ("one offline page of the models whose symmetry is a close call", "add_review", "review", "run"),
    "serve": ("run the HTTP service (flags override PIMECH_* variables)", "add_serve", "serve", "run"),
    "token": ("the service's access tokens (a tokens file holds their SHA-256 only)", "add_token", "token", "run"),
}


class BatchFailed(Exception):
    """Some items of a batch failed (listed already): exit status 1."""


class Parser(argparse.ArgumentParser):
    """Usage errors are bad input: one line, exit status 2."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"pimech: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def loaded(module: str, name: str) -> Any:
    """``name`` of the command module ``module`` (of this package), loading it now; a missing
    extra is bad input."""
    try:
        return getattr(importlib.import_module(f".{module}", __name__), name)
    except ImportError as exc:
        if exc.name is None or exc.name == "pimech" or exc.name.startswith("pimech."):
            raise
        extra = "service" if exc.name.startswith(("pimech_service", "fastapi", "uvicorn", "pydantic")) else \
            "dask" if exc.name.startswith("distributed") else None
        hint = f"; pip install 'pimech[{extra}]'" if extra else ""
        raise PimechError(module, f"needs the {exc.name.split('.')[0]} package, which is not installed{hint}") \
            from None


def _parser(command: str | None) -> argparse.ArgumentParser:
    """The parser, with the flags of ``command`` only: the others need not be built to be listed."""
    parser = Parser(prog="pimech", description="Principal frames, symmetry groups and canonical pose "
                                               "labels of 3D models.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name, (text, builder, _, _) in COMMANDS.items():
        if name == command:
            loaded("flags", builder)(sub, name, text)
        else:
            sub.add_parser(name, help=text)
    return parser


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    """A :class:`~pimech.errors.PimechWarning` is one ``pimech: warning:`` line; others as Python shows them."""
    if issubclass(category, PimechWarning):
        sys.stderr.write(f"pimech: warning: {message}\n")
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def main(argv: list[str] | None = None) -> int:
    configure_process()
    argv = sys.argv[1:] if argv is None else argv
    command = next((a for a in argv if not a.startswith("-")), None)
    try:
        parser = _parser(command)
    except PimechError as exc:  # the command's extra is missing
        sys.stderr.write(f"pimech: {exc}\n")
        return EXIT_BAD_INPUT
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _run(args)


def _runner(command: str) -> Callable[[argparse.Namespace], None]:
    _, _, module, function = COMMANDS[command]
    runner: Callable[[argparse.Namespace], None] = loaded(module, function)
    return runner


def memory_ceiling(args: argparse.Namespace) -> float | None:
    """The memory ceiling of an analysing command's processes (``--max-memory-mb``, or each local
    process's share of the machine), ``None`` for the others."""
    if not hasattr(args, "max_memory_mb"):
        return None
    if args.max_memory_mb is not None:
        if not args.max_memory_mb > 0:
            raise OptionError("max_memory_mb", f"must be a positive number of MB, not {args.max_memory_mb:g}")
        return float(args.max_memory_mb)
    local = 1 if getattr(args, "scheduler", None) or not hasattr(args, "jobs") else args.jobs or os.cpu_count() or 1
    return float(default_ceiling_mb(max(1, local)))


def _run(args: argparse.Namespace) -> int:
    ceiling = None
    try:
        ceiling = memory_ceiling(args)
        limit_memory(ceiling)  # inherited by the command's local workers
        _runner(args.command)(args)
    except PimechError as exc:
        sys.stderr.write(f"pimech: {loaded('flags', 'error_message')(exc)}\n")
        return EXIT_BAD_INPUT
    except BatchFailed as exc:
        sys.stderr.write(f"pimech: {exc}\n")
        return EXIT_FAILED
    except KeyboardInterrupt:
        sys.stderr.write("pimech: interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    except MemoryError:
        if ceiling is None:
            sys.stderr.write("pimech: out of memory\n")
            return EXIT_FAILED
        model = getattr(args, "model", None)
        sys.stderr.write(f"pimech: {f'{model}: ' if model else ''}needs more memory than --max-memory-mb "
                         f"{ceiling:g} allows\n")
        return EXIT_BAD_INPUT
    except RecursionError:
        sys.stderr.write("pimech: input is nested too deeply\n")
        return EXIT_BAD_INPUT
    except Exception as exc:  # a bug of ours: still one line, never a traceback
        sys.stderr.write(f"pimech: {internal_error(exc)}\n")
        return EXIT_FAILED
    return 0
