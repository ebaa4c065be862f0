"""The shipped results page comes out again from the shipped stored episodes."""

import tarfile
from pathlib import Path

from typer.testing import CliRunner

from rotipbot.cli import app

DOCS = Path(__file__).resolve().parents[2] / "docs"


def _numbers(page: str) -> str:
    """The page up to its provenance table (which names when and where it was summarised)."""
    return page.split("## Produced with")[0]


def test_bench_all_stored_writes_the_shipped_results_page_again(tmp_path):
    with tarfile.open(DOCS / "results" / "full-episodes.tar.xz") as tar:
        tar.extractall(tmp_path / "stored", filter="data")
    page = tmp_path / "results.md"
    r = CliRunner().invoke(
        app,
        [
            "bench",
            "all",
            "--stored",
            "--timestep",
            "0.001",
            "--out",
            str(tmp_path / "stored"),
            "--docs",
            str(page),
        ],
    )
    assert r.exit_code == 0, r.output
    assert _numbers(page.read_text()) == _numbers((DOCS / "results.md").read_text())
    for bench in ("contact", "feeding", "grasp", "ablation", "fabrics", "squeeze"):
        assert (tmp_path / "results" / f"{bench}.png").is_file()
