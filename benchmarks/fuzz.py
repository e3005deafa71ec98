"""Coverage-guided fuzzing of every reader and body, under a memory ceiling.

    python -m benchmarks.fuzz TARGET [--seconds N] [--memory-mb MB] [--record]
    python -m benchmarks.fuzz all --seconds 60       # every target in turn
    python -m benchmarks.fuzz --list

Each target (``tests/support/fuzz.py``) is a reader or a request body as a function of bytes; it
may raise only the errors pimech promises for bad input. A run starts from the target's inputs in
``tests/fuzz/<target>/`` (seeds and earlier findings), copied to a working folder, and runs atheris
(libFuzzer over Python bytecode coverage of pimech, its service and trimesh) in a child process held
to ``--memory-mb`` by the operating system (:func:`pimech.process.limit_memory`): a reader that
allocates past it raises ``MemoryError``, which is a finding like any other unexpected exception. A
finding is kept, the run goes on; at the end each kind of finding (exception type and the line that
raised it) is minimised by removing chunks and printed, and ``--record`` writes it as
``tests/fuzz/<target>/finding-<kind>``, a regression input that ``tests/test_fuzz.py`` runs.

One line per target: executions, executions a second, coverage (libFuzzer's edges and features),
inputs the run added, and findings.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "fuzz"
#: The modules whose bytecode coverage guides the fuzzer.
INSTRUMENTED = ["pimech", "pimech_service", "trimesh"]
#: An input that takes longer than this is a finding (libFuzzer stops the run at it).
INPUT_TIMEOUT_S = 20
#: A slow input (libFuzzer reports those past 10 s, instrumented) is a finding when it takes longer
#: than this again without instrumentation; otherwise it is counted as slowed by the fuzzing alone.
SLOW_S = 2.0
#: The largest input the fuzzer makes: a reader's bugs show in small files.
MAX_LEN = 65536


def _child(target: str, findings: Path, memory_mb: float, fuzzer_args: list[str]) -> None:
    """The fuzzing process: import the targets under instrumentation, then hand control to atheris."""
    import atheris

    # The targets (and so pimech) are imported here, inside the instrumentation: a module imported
    # before it would give the fuzzer no coverage to follow.
    with atheris.instrument_imports(include=INSTRUMENTED):
        from pimech.process import configure_process, limit_memory
        from tests.support import fuzz

    configure_process()
    limit_memory(memory_mb)
    smallest: dict[str, int] = {}

    def one_input(data: bytes) -> None:
        exc = fuzz.finding(target, data)
        if exc is None:
            return
        kind = fuzz.signature(exc)
        # Each kind's first input (a MemoryError may follow from what an earlier input left) and its
        # smallest, for the parent to classify again and minimise.
        if kind not in smallest:
            (findings / f"first-{_slug(kind)}").write_bytes(data)
            sys.stderr.write(f"FINDING {kind}: {str(exc)[:160]}\n")
        if len(data) < smallest.get(kind, 1 << 62):
            smallest[kind] = len(data)
            (findings / f"small-{_slug(kind)}").write_bytes(data)

    atheris.Setup([sys.argv[0], *fuzzer_args], one_input)
    atheris.Fuzz()


def _slug(kind: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "-", kind).strip("-")


def _stats(output: str) -> dict[str, int]:
    """Executions and coverage from libFuzzer's output."""
    out = {"executions": 0, "cov": 0, "ft": 0}
    m = re.search(r"stat::number_of_executed_units:\s*(\d+)", output)
    if m:
        out["executions"] = int(m.group(1))
    for line in output.splitlines():
        m = re.search(r"cov: (\d+) ft: (\d+)", line)
        if m:
            out["cov"], out["ft"] = max(out["cov"], int(m.group(1))), max(out["ft"], int(m.group(2)))
    return out


def run(target: str, seconds: float, memory_mb: float, record: bool) -> dict[str, object]:
    """Fuzz ``target`` for ``seconds``; its figures and its minimised findings."""
    from tests.support import fuzz  # the parent minimises without instrumentation

    work = Path(tempfile.mkdtemp(prefix=f"pimech-fuzz-{target}-"))
    corpus, findings = work / "corpus", work / "findings"
    corpus.mkdir()
    findings.mkdir()
    for path in sorted((CORPUS / target).glob("*")):
        shutil.copy(path, corpus / path.name)
    started_with = len(list(corpus.iterdir()))
    args = [str(corpus), f"-max_total_time={int(seconds)}", f"-timeout={INPUT_TIMEOUT_S}", "-rss_limit_mb=0",
            f"-max_len={MAX_LEN}", "-print_final_stats=1", f"-artifact_prefix={findings}/"]
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "benchmarks.fuzz", "--child", target, "--findings", str(findings),
                           "--memory-mb", str(memory_mb), "--", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=seconds + 300, env={**os.environ, "PYTHONPATH": str(ROOT)})
    elapsed = time.perf_counter() - started
    stats = _stats(proc.stderr)
    kinds: dict[str, bytes] = {}
    spurious = 0
    for path in sorted(findings.iterdir(), key=lambda p: p.stat().st_size):
        data = path.read_bytes()
        exc = fuzz.finding(target, data)
        if exc is not None:
            kinds.setdefault(fuzz.signature(exc), data)
        elif path.name.startswith("slow-unit"):  # slow under instrumentation: how slow is it without?
            started = time.perf_counter()
            fuzz.finding(target, data)
            again = time.perf_counter() - started
            if again > SLOW_S:
                kinds.setdefault(f"libFuzzer-slow-{again:.0f}s", data)
            else:
                spurious += 1
        elif not path.name.startswith(("first-", "small-")):  # libFuzzer's own: a crash or a timeout
            kinds.setdefault(f"libFuzzer-{path.name.split('-')[0]}", data)
        else:  # raised only in the fuzzing process (after what earlier inputs left): kept as it was
            kinds.setdefault(f"in-process-{path.name.split('-', 1)[1]}", data)
    minimised = {kind: (fuzz.minimise(target, data, kind) if not kind.startswith(("libFuzzer", "in-process"))
                        else data) for kind, data in kinds.items()}
    if record:
        for kind, data in minimised.items():
            (CORPUS / target / f"finding-{_slug(kind)}").write_bytes(data)
    added = len(list(corpus.iterdir())) - started_with
    shutil.rmtree(work, ignore_errors=True)
    return {"target": target, "seconds": elapsed, **stats, "added": added, "findings": minimised,
            "slow_only_instrumented": spurious,
            "exit": proc.returncode,
            "tail": proc.stderr[-1500:] if proc.returncode not in (0,) and not minimised else ""}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("target", nargs="?", help="a target, or 'all'")
    parser.add_argument("--seconds", type=float, default=60.0, help="how long to fuzz each target (default 60)")
    parser.add_argument("--memory-mb", type=float, default=1024.0,
                        help="the fuzzing process's memory ceiling (default 1024: no input of at most 64 KiB "
                             "may need more)")
    parser.add_argument("--record", action="store_true",
                        help="write each minimised finding as tests/fuzz/<target>/finding-<kind>")
    parser.add_argument("--list", action="store_true", help="list the targets")
    parser.add_argument("--child", metavar="TARGET", help=argparse.SUPPRESS)
    parser.add_argument("--findings", type=Path, help=argparse.SUPPRESS)
    argv = sys.argv[1:]
    fuzzer_args = argv[argv.index("--") + 1:] if "--" in argv else []  # the child's libFuzzer flags
    args = parser.parse_args(argv[: argv.index("--")] if "--" in argv else argv)
    if args.child:
        _child(args.child, args.findings, args.memory_mb, fuzzer_args)
        return
    from tests.support.fuzz import TARGETS

    if args.list or not args.target:
        print("\n".join(TARGETS))
        return
    targets = list(TARGETS) if args.target == "all" else [args.target]
    unknown = [t for t in targets if t not in TARGETS]
    if unknown:
        parser.error(f"unknown target {unknown[0]!r}; one of: {', '.join(TARGETS)}, all")
    print(f"{'target':<20}{'seconds':>8}{'execs':>10}{'execs/s':>9}{'cov':>7}{'ft':>7}{'added':>7}{'findings':>9}")
    for target in targets:
        row = run(target, args.seconds, args.memory_mb, args.record)
        findings = row["findings"]
        assert isinstance(findings, dict)
        rate = float(row["executions"]) / max(float(row["seconds"]), 1e-9)  # type: ignore[arg-type]
        print(f"{target:<20}{row['seconds']:>8.0f}{row['executions']:>10}{rate:>9.0f}{row['cov']:>7}{row['ft']:>7}"
              f"{row['added']:>7}{len(findings):>9}", flush=True)
        for kind, data in findings.items():
            shown = data if len(data) <= 512 else data[:512] + b"..."
            print(f"    finding {kind}: {len(data)} bytes after minimising: {shown!r}")
        if row["slow_only_instrumented"]:
            print(f"    {row['slow_only_instrumented']} input(s) slow only under instrumentation "
                  f"(at most {SLOW_S:g} s again without): not findings")
        if row["tail"]:
            print(f"    the fuzzer exited {row['exit']}:\n{row['tail']}")


if __name__ == "__main__":
    main()
