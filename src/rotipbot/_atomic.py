"""Atomic file writes: a crash mid-write never leaves a half-written result or calibration."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def write_atomic(path: str | os.PathLike[str], write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it over ``path``."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=target.suffix)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)  # mkstemp makes files private; results are meant to be shared
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def _finite(x: Any) -> Any:
    """``x`` with every NaN or infinity as None: JSON has no NaN, and a reader must not get one."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    return write_atomic(
        path,
        lambda p: p.write_text(json.dumps(_finite(data), indent=2, allow_nan=False, default=_numpy) + "\n"),
    )


def _numpy(x: Any) -> Any:
    """numpy scalars and arrays as JSON numbers and lists (non-finite ones as None)."""
    if hasattr(x, "tolist"):
        return _finite(x.tolist())
    raise TypeError(f"{type(x).__name__} is not JSON serialisable")
