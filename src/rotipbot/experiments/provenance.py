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

import numpy as np

from rotipbot._atomic import write_json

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
        "cpu": cpu_model(),
    }


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """The processor as the OS names it, with its clock where the OS reports one."""
    try:
        lines = cpuinfo.read_text().splitlines()
    except OSError:
        return platform.processor() or "unknown"
    field = lambda key: [ln.split(":", 1)[1].strip() for ln in lines if ln.split(":", 1)[0].strip() == key]
    name = (field("model name") or [platform.processor() or "unknown"])[0]
    mhz = field("cpu MHz")
    return f"{name}, {float(mhz[0]):.0f} MHz" if mhz else name


def reference_workload_ms(repeats: int = 7) -> float:
    """Median milliseconds of one fixed mix of interpreted Python and vectorised numpy on
    one core, the kind of work the timed benches do: recorded beside their timings so that
    a slower host can be told from slower code (the same host has given timings 1.7x apart
    on different days)."""
    a = np.random.default_rng(0).random((480, 640, 3), dtype=np.float32)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        total = 0
        for i in range(200_000):
            total += i
        for _ in range(10):
            np.sqrt(a * a + 1.0).sum(axis=2)
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def host() -> dict[str, Any]:
    """The machine a timing was taken on and how fast it was then."""
    return {"cpu": _static()["cpu"], "cores": os.cpu_count(), "reference_ms": reference_workload_ms()}


def environment() -> dict[str, Any]:
    return {**_static(), "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def write_result(path: Path, result: dict[str, Any]) -> Path:
    """A bench's result, written atomically with the environment it ran in (versions, commit,
    machine, time), so that a stored number can be told from one of other code."""
    return write_json(path, {**result, "environment": environment()})


def episodes_run(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Which commits and when the stored episodes of a summary ran: a summary made later from
    stored episodes (``--stored``) says what it summarised, not only when."""
    envs = [r["environment"] for r in results if isinstance(r.get("environment"), dict)]
    times = sorted(str(e["time"]) for e in envs if e.get("time"))
    return {
        "commits": sorted({str(e["commit"]) for e in envs if e.get("commit")}),
        "first": times[0] if times else None,
        "last": times[-1] if times else None,
        # episodes summarised from an earlier version of the simulation and strategy (--stored)
        "results_versions": sorted({int(r["results_version"]) for r in results if "results_version" in r}),
        # learned episodes summarised from earlier shipped models or perception code (--stored)
        "earlier_perception": sorted(
            {
                f"models {c['models']}, perception version {c['perception_version']}"
                for r in results
                if isinstance(c := r.get("perception_code"), dict)
            }
        ),
    }
