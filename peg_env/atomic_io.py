"""Atomic file writes: a temp file in the target's folder, fsync, then `os.replace`.

Every file pih writes goes through here, so a crash or Ctrl-C never leaves a half-written
dataset, model, demonstration, table or figure behind (readers see the old file or the new one).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np


@contextmanager
def atomic_writer(path: str | os.PathLike[str]) -> Iterator[IO[bytes]]:
    """Binary file handle whose content replaces `path` only if the block completes."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    with atomic_writer(path) as fh:
        fh.write(text.encode("utf-8"))
    return Path(path)


def savez_atomic(path: str | os.PathLike[str], arrays: dict[str, Any],
                 compressed: bool = False) -> Path:
    with atomic_writer(path) as fh:
        (np.savez_compressed if compressed else np.savez)(fh, **arrays)
    return Path(path)
