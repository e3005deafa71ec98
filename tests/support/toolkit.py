"""The BOP toolkit itself (``../shared/reference/bop_toolkit``, MIT, a fixed commit): the oracle the
scoring tests compare with, imported as it is published, never copied."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2].parent / "shared" / "reference" / "bop_toolkit"
if not (ROOT / "bop_toolkit_lib").is_dir():
    raise ImportError(f"the BOP toolkit is not at {ROOT}: the scoring tests compare with it")
sys.path.insert(0, str(ROOT))

from bop_toolkit_lib import misc, pose_error, pose_matching, score  # noqa: E402

__all__ = ["ROOT", "misc", "pose_error", "pose_matching", "score"]
