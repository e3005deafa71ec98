"""Output folders a batch job owns, and nothing else.

A job writes only below its output folder, never inside one of its inputs
(every target is resolved, symbolic links included), and replaces only the
files it wrote itself. What it wrote is recorded by hash in a small manifest
per folder, written *before* the files (the hashes are ``pending``) and again
after them, so a run killed at any moment leaves every file either as it was
or as intended, and both are recognised as the job's own. A file with any
other content, edited by hand or made by another program, is never replaced.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from ..errors import OutputError
from ..files import read_regular, remove_temporaries, write_atomic

#: A manifest lists a few names and hashes; anything larger is not ours.
MANIFEST_LIMIT = 1 << 20


def _sha256(data: bytes | bytearray) -> str:
    return hashlib.sha256(data).hexdigest()


def refuse_inside(target: Path, inputs: list[Path]) -> None:
    """Raise :class:`OutputError` if ``target`` (resolved) is, or lies inside, one of ``inputs``."""
    resolved = target.resolve()
    for root in inputs:
        root = root.resolve()
        if resolved == root or root in resolved.parents:
            shown = "" if resolved == target.absolute() else f" (it resolves to {resolved})"
            raise OutputError(str(target), f"lies inside the input {root}{shown}; nothing is written inside an input")


def read_manifest(path: Path) -> dict[str, Any]:
    """The manifest at ``path``; ``{}`` when there is none."""
    if not os.path.lexists(path):
        return {}
    data = read_regular(path, MANIFEST_LIMIT, error=OutputError)
    try:
        doc = json.loads(data)
    except ValueError:
        doc = None
    if not isinstance(doc, dict):
        raise OutputError(str(path), "is not a manifest pimech wrote; remove it to write this folder")
    return doc


def _hashes(section: Any) -> dict[str, str]:
    return {k: v for k, v in section.items() if isinstance(v, str)} if isinstance(section, dict) else {}


def _current_hash(path: Path) -> str | None:
    """The hash of the file at ``path``; ``None`` when there is none. Refuses links and non-regular files."""
    if not os.path.lexists(path):
        return None
    if path.is_symlink():
        raise OutputError(str(path), "is a symbolic link, not a file pimech wrote; it is not replaced")
    return _sha256(read_regular(path, 1 << 40, error=OutputError))


def is_complete(folder: Path, manifest: str, core: dict[str, Any]) -> bool:
    """Whether ``folder`` holds exactly what a finished write of ``core`` left there."""
    try:
        doc = read_manifest(folder / manifest)
        outputs = _hashes(doc.get("outputs"))
        if doc.get("pending") or {k: v for k, v in doc.items() if k not in ("outputs", "pending")} != core:
            return False
        return bool(outputs) and all(_current_hash(folder / name) == digest for name, digest in outputs.items())
    except OutputError:
        return False


def _owns(previous: dict[str, Any], name: str, digest: str) -> bool:
    if isinstance(previous.get("outputs"), list):  # a manifest of pimech 2.0: names without hashes
        return name in previous["outputs"]
    return digest in (_hashes(previous.get("outputs")).get(name), _hashes(previous.get("pending")).get(name))


def check_replaceable(folder: Path, manifest: str, names: list[str]) -> dict[str, str]:
    """The hashes of the ``names`` present in ``folder``, each checked to be this job's own.

    Raises :class:`OutputError` for the first that is not.
    """
    previous = read_manifest(folder / manifest)
    present: dict[str, str] = {}
    for name in names:
        digest = _current_hash(folder / name)
        if digest is not None and not _owns(previous, name, digest):
            raise OutputError(str(folder / name), "exists and is not what pimech wrote there (edited, or another "
                                                  "program's); it is not replaced: remove it, or choose another "
                                                  "output folder")
        if digest is not None:
            present[name] = digest
    return present


def write_owned(folder: Path, manifest: str, core: dict[str, Any], files: dict[str, bytes | bytearray]) -> None:
    """Write ``files`` into ``folder`` (atomically each), recorded with ``core`` in ``manifest``.

    Raises :class:`OutputError`, before writing anything, when a target exists
    and is not a file this job wrote (its hash is not in the folder's manifest).
    """
    present = check_replaceable(folder, manifest, list(files))
    remove_temporaries(folder, [*files, manifest])
    intended = {name: _sha256(data) for name, data in files.items()}
    write_atomic(folder / manifest, json.dumps({**core, "outputs": present, "pending": intended},
                                               sort_keys=True).encode())
    for name, data in files.items():
        write_atomic(folder / name, data)
    write_atomic(folder / manifest, json.dumps({**core, "outputs": intended, "pending": {}}, sort_keys=True).encode())
