"""The lock files pin every dependency pyproject.toml declares, to versions within its ranges."""

import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]


def pins(name: str) -> dict[str, str]:
    rows = [r.strip() for r in (ROOT / name).read_text().splitlines() if r.strip() and not r.startswith("#")]
    return {r.split("==")[0].lower().replace("_", "-"): r.split("==")[1] for r in rows}


@pytest.mark.parametrize("lock, extras", [("requirements.lock", ()), ("requirements-test.lock", ("test",))])
def test_every_declared_dependency_is_pinned_within_its_range(lock, extras):
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = [Requirement(r) for r in project["dependencies"]] + [
        Requirement(r) for e in extras for r in project["optional-dependencies"][e]
    ]
    pinned = pins(lock)
    for req in declared:
        name = req.name.lower().replace("_", "-")
        assert name in pinned, f"{lock} does not pin {req.name}"
        assert req.specifier.contains(pinned[name]), (
            f"{lock} pins {req.name}=={pinned[name]}, outside {req.specifier}"
        )


def test_the_test_lock_extends_the_runtime_lock_with_the_same_versions():
    rt, test = pins("requirements.lock"), pins("requirements-test.lock")
    assert {k: test.get(k) for k in rt} == rt
