"""Task functions of test_batch.py that Ray workers import by name (the loopback cluster puts test/ on their
path): they kill their own worker process, as a crash or the OOM killer would."""

from __future__ import annotations

import os
from pathlib import Path

TEST_DIR = Path(__file__).resolve().parent


def die_once(marker: str) -> str:
    """Kill this worker the first time (``marker`` does not exist yet); return ``"ok"`` on the retry."""
    p = Path(marker)
    if not p.exists():
        p.write_text("died once")
        os._exit(1)
    return "ok"


def die_always(_marker: str) -> str:
    os._exit(1)


def failed(_marker: str, message: str) -> str:
    return f"failed: {message}"
