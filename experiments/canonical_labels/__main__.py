"""``python -m experiments.canonical_labels [--quick] [--out DIR] [--models DIR] [--partial]``."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from dataclasses import replace
from pathlib import Path

from .data import GROUP_TYPES
from .run import FULL, QUICK, run, tasks_for

DEFAULT_OUT = Path(__file__).parent / "results"


def main(argv: list[str] | None = None) -> int:
    args_list = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog="python -m experiments.canonical_labels",
                                     description="Train one pose network per label scheme and compare them.")
    parser.add_argument("--quick", action="store_true", help="a smoke-sized run (about 2 minutes on 2 cores)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="where the results go (default: %(default)s)")
    parser.add_argument("--models", type=Path,
                        help="also every mesh in this folder (true symmetries from its models_info.json, if any)")
    parser.add_argument("--partial", action="store_true", help="partial views: a random half-space cut per cloud")
    parser.add_argument("--groups", default=",".join(GROUP_TYPES),
                        help="analytic objects, by group type (default: %(default)s; '' for none)")
    parser.add_argument("--seeds", default="0",
                        help="comma-separated; each fixes the placements, clouds, poses, initialisation and "
                             "batches (default: %(default)s)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes (one per core)")
    parser.add_argument("--steps", type=int, help="training steps per object (overrides the preset)")
    args = parser.parse_args(args_list)
    groups = tuple(g for g in args.groups.split(",") if g)
    try:
        seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        seeds = []

    def fail(message: str) -> int:
        print(f"error: {message}", file=sys.stderr)
        return 2

    unknown = [g for g in groups if g not in GROUP_TYPES]
    if unknown:
        return fail(f"--groups: no analytic object for {', '.join(unknown)}; use some of {', '.join(GROUP_TYPES)}")
    if args.models is not None and not args.models.is_dir():
        return fail(f"--models {args.models}: not a folder")
    if args.jobs < 1 or (args.steps is not None and args.steps < 1):
        return fail("--jobs and --steps must be at least 1")
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        return fail(f"--seeds {args.seeds!r}: give distinct whole numbers ≥ 0, comma-separated")
    try:
        import jax  # noqa: F401
        import matplotlib  # noqa: F401
        import optax  # noqa: F401
    except ImportError as exc:
        return fail(f"{exc.name} is missing: install the extra, pip install 'pimech[experiments]'")
    config = QUICK if args.quick else FULL
    config = replace(config, partial=args.partial, **({"steps": args.steps} if args.steps else {}))
    try:
        tasks = tasks_for(groups, args.models)
    except ValueError as exc:
        return fail(str(exc))
    if not tasks:
        return fail("nothing to run: give --groups or --models")
    command = " ".join(["python -m experiments.canonical_labels", *map(shlex.quote, args_list)])
    results = run(tasks, config, seeds, args.jobs, args.out, command)
    print(f"{args.out / 'results.md'} ({results['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
