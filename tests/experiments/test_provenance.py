"""The code version a result records: dirty only when the code it ran differs from the commit."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from rotipbot.experiments.provenance import commit, cpu_model, episodes_run

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _git(root, *args):
    subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True)


def test_edited_docs_leave_the_commit_clean_and_edited_code_does_not(tmp_path):
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "mod.py").write_text("x = 1\n")
    (tmp_path / "README.md").write_text("numbers\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", "-A")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "first")
    sha = subprocess.run(
        ["git", "-C", str(tmp_path), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    assert commit(tmp_path) == sha
    (tmp_path / "README.md").write_text("new numbers\n")
    assert commit(tmp_path) == sha
    (tmp_path / "src" / "mod.py").write_text("x = 2\n")
    assert commit(tmp_path) == sha + "+dirty"


def test_no_checkout_no_commit(tmp_path):
    assert commit(tmp_path) is None


def test_a_summary_of_stored_episodes_says_which_commits_ran_them_and_when():
    env = lambda c, t: {"environment": {"commit": c, "time": t}}  # noqa: E731
    ran = episodes_run(
        [
            env("b2", "2026-01-02T00:00:00Z"),
            env("a1", "2026-01-01T00:00:00Z"),
            {**env("b2", "2026-01-03T00:00:00Z"), "results_version": 9},  # summarised from an older run
            {"perception_code": {"models": "0123abcd", "perception_version": 3}},  # earlier shipped models
        ]
        + [{"wall_s": 1.0}]  # a result from before episodes recorded their environment
    )
    assert ran == {
        "commits": ["a1", "b2"],
        "first": "2026-01-01T00:00:00Z",
        "last": "2026-01-03T00:00:00Z",
        "results_versions": [9],
        "earlier_perception": ["models 0123abcd, perception version 3"],
    }
    assert episodes_run([]) == {
        "commits": [],
        "first": None,
        "last": None,
        "results_versions": [],
        "earlier_perception": [],
    }


def test_the_cpu_is_named_with_its_clock(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text(
        "processor\t: 0\nmodel name\t: AMD EPYC 7B13\ncpu MHz\t\t: 2449.998\n"
        "processor\t: 1\nmodel name\t: AMD EPYC 7B13\ncpu MHz\t\t: 2449.998\n"
    )
    assert cpu_model(info) == "AMD EPYC 7B13, 2450 MHz"
    assert cpu_model(tmp_path / "missing")  # another OS: whatever the platform says, never empty
