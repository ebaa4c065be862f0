"""What a result was produced with: package versions, code version, machine, time."""

from __future__ import annotations

import functools
import os
import platform
import subprocess
import time
from importlib import metadata
from pathlib import Path
from typing import Any

PACKAGES = (
    "rotipbot",
    "numpy",
    "scipy",
    "mujoco",
    "onnxruntime",
    "opencv-contrib-python-headless",
    "pytransform3d",
)


CODE_PATHS = ("src", "pyproject.toml", "requirements.lock")  # what a result depends on; docs and tests do not


def commit(root: Path | None = None) -> str | None:
    """The git commit of the checkout this package runs from (or ``root``), with '+dirty'
    when its code differs from that commit: a README edited during a bench leaves it clean."""
    root = Path(__file__).resolve().parents[3] if root is None else root
    if not (root / ".git").exists():
        return None
    try:
        sha = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS],
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return sha + ("+dirty" if dirty else "")


@functools.cache
def _static() -> dict[str, Any]:
    """Read once per process: the code and packages it loaded, not what the checkout has become since."""
    versions = {}
    for p in PACKAGES:
        try:
            versions[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            versions[p] = None
    return {
        "versions": versions,
        "commit": commit(),
        "python": platform.python_version(),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()}",
    }


def environment() -> dict[str, Any]:
    return {**_static(), "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def episodes_run(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Which commits and when the stored episodes of a summary ran: a summary made later from
    stored episodes (``--stored``) says what it summarised, not only when."""
    envs = [r["environment"] for r in results if isinstance(r.get("environment"), dict)]
    times = sorted(str(e["time"]) for e in envs if e.get("time"))
    return {
        "commits": sorted({str(e["commit"]) for e in envs if e.get("commit")}),
        "first": times[0] if times else None,
        "last": times[-1] if times else None,
    }
