import json

import pytest
from typer.testing import CliRunner

from rotipbot.cli import app
from rotipbot.sensor import load_calibration

runner = CliRunner()


def test_calibration_workflow_end_to_end(tmp_path):
    r = runner.invoke(
        app, ["calibrate", "synthetic", "--out", str(tmp_path / "set"), "--offset-mm", "0.5", "-0.2", "22.4"]
    )
    assert r.exit_code == 0, r.output
    r = runner.invoke(
        app,
        [
            "calibrate",
            "intrinsics",
            str(tmp_path / "set" / "checkerboard"),
            "--out",
            str(tmp_path / "intr.json"),
        ],
    )
    assert r.exit_code == 0, r.output
    r = runner.invoke(
        app,
        [
            "calibrate",
            "offsets",
            str(tmp_path / "set" / "offsets" / "manifest.json"),
            "--base",
            str(tmp_path / "intr.json"),
            "--out",
            str(tmp_path / "cal.json"),
        ],
    )
    assert r.exit_code == 0, r.output
    cal = load_calibration(tmp_path / "cal.json")
    truth = load_calibration(tmp_path / "set" / "truth.json")
    assert abs(cal.intrinsics.fx - truth.intrinsics.fx) < 1.0
    assert all(abs(a - b) < 1e-4 for a, b in zip(cal.membrane.offset, truth.membrane.offset))


def test_bad_calibration_is_a_clear_error(tmp_path):
    (tmp_path / "bad.json").write_text(json.dumps({"format": "rotipbot-sensor-calibration", "version": 1}))
    r = runner.invoke(app, ["sensor", "info", "--calibration", str(tmp_path / "bad.json")])
    assert r.exit_code == 2
    assert "missing key 'image'" in r.output


def test_sensor_info_default():
    r = runner.invoke(app, ["sensor", "info"])
    assert r.exit_code == 0 and "rotip_default" in r.output


def test_sim_record_gif(tmp_path):
    out = tmp_path / "clip.gif"
    r = runner.invoke(app, ["sim", "record", "--out", str(out), "--sheets", "1", "--roll-time", "0.3"])
    assert r.exit_code == 0, r.output
    assert out.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    r = runner.invoke(app, ["sim", "record", "--out", str(tmp_path / "clip.avi"), "--sheets", "1"])
    assert r.exit_code == 2 and ".mp4 or .gif" in r.output


def test_sim_rejects_unknown_material(tmp_path):
    r = runner.invoke(app, ["sim", "record", "--out", str(tmp_path / "x.gif"), "--material", "cardboard"])
    assert r.exit_code == 2 and "unknown material" in r.output


def test_each_system_bench_offers_the_same_options_and_runs_its_own_bench(monkeypatch):
    import rotipbot.cli.bench_system as cli

    calls = []
    monkeypatch.setattr(cli, "_system_bench", lambda name, *a, **kw: calls.append(name) or {})
    for name in ("contact", "feeding", "grasp", "ablation", "fabrics", "perception"):
        r = runner.invoke(app, ["bench", name, "--help"])
        assert r.exit_code == 0 and "--seed" in r.output and "---" not in r.output  # no internal option leaks
        assert runner.invoke(app, ["bench", name, "--out", "unused"]).exit_code == 0
    assert calls == ["contact", "feeding", "grasp", "ablation", "fabrics", "perception"]


def test_stored_summarises_only_the_episodes_on_disk(tmp_path):
    """A look at a long bench in progress: two of the quick contact bench's 16 trials are
    stored; --stored summarises those two and runs nothing."""
    from rotipbot.experiments.system.contact import contact_jobs
    from rotipbot.experiments.system.runner import run_jobs

    out = tmp_path / "contact"
    run_jobs([j for j in contact_jobs(quick=True) if j[1][0] == "vision"][:2], out)
    r = runner.invoke(
        app, ["bench", "contact", "--quick", "--stored", "--perception", "oracle", "--out", str(out)]
    )
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "contact.json").read_text())
    assert (summary["episodes_stored"], summary["episodes_total"]) == (2, 16)
    assert summary["methods"]["vision"]["trials"] == 2 and list(summary["methods"]) == ["vision"]
    spent = sum(json.loads(f.read_text())["wall_s"] for f in (out / "episodes").glob("*.json"))
    assert f"| contact | 2 of 16 | {spent:.0f} |" in r.output  # the report says what the stored trials cost
    assert len(list((out / "episodes").glob("*.json"))) == 2
    r = runner.invoke(
        app,
        [
            "bench",
            "contact",
            "--quick",
            "--stored",
            "--perception",
            "oracle",
            "--out",
            str(tmp_path / "empty"),
        ],
    )
    assert r.exit_code == 2 and "no stored episodes" in r.output
    # bench all --stored: the report of what is stored, benches with nothing stored left out
    r = runner.invoke(
        app, ["bench", "all", "--quick", "--stored", "--perception", "oracle", "--out", str(tmp_path)]
    )
    assert r.exit_code == 0, r.output
    report = (tmp_path / "report.md").read_text()
    assert (
        "## Two-finger contact (Table II)" in report
        and "| contact | 2 of 16 |" in report
        and "## Ablation" not in report
    )
    assert "Summarised from the stored episodes" in report and "![contact](contact/contact.png)" in report
    assert len(list((out / "episodes").glob("*.json"))) == 2 and (out / "contact.png").is_file()
    assert "## The paper's trends" in report and "| not run |" in report  # nothing judged without its bench
    # --docs: the same report as a page of the docs, its figures in the folder named like it
    docs = tmp_path / "docs" / "results.md"
    r = runner.invoke(
        app,
        [
            "bench",
            "all",
            "--quick",
            "--stored",
            "--perception",
            "oracle",
            "--out",
            str(tmp_path),
            "--docs",
            str(docs),
        ],
    )
    assert r.exit_code == 0, r.output
    page = docs.read_text()
    same = lambda text: text.split("## Produced with")[0]  # noqa: E731 - below it, when each summary was made
    assert same(page) == same(report) and "![contact](results/contact.png)" in page
    assert (tmp_path / "docs" / "results" / "contact.png").read_bytes() == (out / "contact.png").read_bytes()


def test_the_squeeze_bench_names_an_unknown_sheet_model(tmp_path):
    r = runner.invoke(app, ["bench", "squeeze", "--sheet", "cloth", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "unknown sheet model 'cloth'" in r.output
    assert not any(tmp_path.iterdir())


def test_a_stored_squeeze_without_its_figure_is_drawn_again(tmp_path):
    """Stored results unpacked from an archive hold the squeeze study's JSON only: bench all
    --stored judges its trends and draws its figure for the docs from it."""
    from rotipbot._atomic import write_json
    from rotipbot.experiments.squeeze import SqueezeConfig, run_squeeze

    cfg = SqueezeConfig(squeeze_time=0.3, feed_sheets=2, feed_time=0.3)
    write_json(tmp_path / "squeeze" / "squeeze.json", run_squeeze(cfg))
    docs = tmp_path / "docs" / "results.md"
    r = runner.invoke(
        app,
        ["bench", "all", "--stored", "--perception", "oracle", "--out", str(tmp_path), "--docs", str(docs)],
    )
    assert r.exit_code == 0, r.output
    assert (tmp_path / "squeeze" / "squeeze.png").is_file() and (
        docs.parent / "results" / "squeeze.png"
    ).is_file()
    assert "![squeeze](results/squeeze.png)" in docs.read_text()


def test_errors_keep_their_brackets_and_options_are_checked(tmp_path):
    import cv2
    import numpy as np

    cv2.imwrite(str(tmp_path / "f.png"), np.zeros((480, 640, 3), np.uint8))
    (tmp_path / "m.json").write_text(
        json.dumps(
            {"reference": "f.png", "presses": [{"image": "f.png", "normal_C": [0, 0, 0], "depth_m": 0.001}]}
        )
    )
    r = runner.invoke(app, ["calibrate", "presses", str(tmp_path / "m.json"), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and "[0.0, 0.0, 0.0]" in r.output  # not eaten as console markup
    r = runner.invoke(app, ["train", "segmentation", "--input-hw", "12", "--data", str(tmp_path)])
    assert r.exit_code == 2 and "HEIGHTxWIDTH" in r.output


def test_an_unwritable_output_folder_is_refused_before_any_work(tmp_path):
    (tmp_path / "file").write_text("")
    r = runner.invoke(app, ["bench", "plane", "--out", str(tmp_path / "file" / "sub")])
    assert r.exit_code == 2 and "cannot write into" in r.output


@pytest.mark.parametrize("steer", ["oracle", "learned"])
def test_count_replay_scores_stored_feedings_without_simulating_them(tmp_path, steer):
    """One stored feeding of two sheets, whose ends roll past the axis at frames 10 and 40:
    both perceptions stop on the right sheet at both targets, whichever steered it."""
    frames = []
    for f in range(80):
        ends = [-0.006 + (f - s) * 0.0006 for s in (0, 30) if f >= s]
        frames.append({"t": f / 30, "fed": sum(x > 0 for x in ends), "oracle": ends, "learned": ends})
    from rotipbot.sim.feed_records import RECORD_VERSION, FeedRecordConfig, record_name

    cfg = FeedRecordConfig(materials=("printer",), seeds=(1,), n_sheets=3, target=2).to_dict()
    from rotipbot.experiments.counter_replay import record_code

    code = record_code(steer)  # recorded by this code: replayed, not recorded again
    record = {"version": RECORD_VERSION, "material": "printer", "seed": 1, "config": cfg, "step_m": 0.0006}
    record |= {"steer": steer, "code": code, "frames": frames}
    (tmp_path / "feedings").mkdir()
    (tmp_path / "feedings" / f"{record_name('printer', 1, steer)}.json").write_text(json.dumps(record))
    args = ["bench", "count-replay", "--out", str(tmp_path), "--materials", "printer", "--seeds", "1"]
    r = runner.invoke(
        app, [*args, "--target", "2", "--n-sheets", "3", "--steer", steer, "--conf", "0.25,0.4"]
    )
    assert r.exit_code == 0, r.output
    result = json.loads((tmp_path / "count-replay.json").read_text())
    assert result["steer"] == steer and [x["conf"] for x in result["replays"]] == [0.25, 0.4]
    assert result["edges"] is None  # the shipped finder
    assert result["environment"]["versions"]["onnxruntime"]  # the versions it replayed with
    for x in result["replays"]:  # the record keeps no scores: every threshold replays the same edges
        assert x["materials"]["printer"]["learned"] == {"exact": 2, "targets": 2, "share": 1.0}
    assert (tmp_path / "count-replay.png").is_file()
    r = runner.invoke(app, ["bench", "count-replay", "--out", str(tmp_path), "--seeds", "one"])
    assert r.exit_code == 2 and "--seeds" in r.output
    for bad in ("high", "0.25,1.5"):
        r = runner.invoke(app, [*args, "--conf", bad])
        assert r.exit_code == 2 and "--conf" in r.output
    r = runner.invoke(app, [*args, "--steer", "magic"])
    assert r.exit_code == 2 and "steer must be one of oracle, learned" in r.output


def test_the_demo_and_the_benches_run_on_the_shipped_models_unless_told(monkeypatch, tmp_path):
    import rotipbot.experiments.demo as demo_module
    import rotipbot.experiments.system.runner as runner_module

    seen: list[str] = []

    class Seen(Exception):
        pass

    def take_demo(out, cfg, *a, **kw):
        seen.append(cfg.perception)
        raise Seen

    def take_jobs(jobs, *a, **kw):
        seen.append({c.perception for k, c in jobs if k == "episode"})
        raise Seen

    monkeypatch.setattr(demo_module, "run_demo", take_demo)
    monkeypatch.setattr(runner_module, "run_jobs", take_jobs)
    for args in (["demo"], ["demo", "--perception", "oracle"], ["bench", "grasp", "--quick"]):
        r = runner.invoke(app, [*args, "--out", str(tmp_path / "out")])
        assert isinstance(r.exception, Seen), r.output
    assert seen == ["learned", "oracle", {"learned"}]


def test_the_demo_grasps_its_target_from_a_deeper_stack_at_the_given_step(monkeypatch, tmp_path):
    import rotipbot.experiments.demo as demo_module

    seen = []

    class Seen(Exception):
        pass

    def take_demo(out, cfg, *a, **kw):
        seen.append((cfg.n_sheets, cfg.target, cfg.timestep))
        raise Seen

    monkeypatch.setattr(demo_module, "run_demo", take_demo)
    for args in ([], ["--sheets", "6", "--target", "6", "--timestep", "0.001"]):
        r = runner.invoke(app, ["demo", *args, "--out", str(tmp_path / "out")])
        assert isinstance(r.exception, Seen), r.output
    assert seen == [(15, 10, 0.0005), (6, 6, 0.001)]
    r = runner.invoke(app, ["demo", "--sheets", "5", "--target", "6", "--out", str(tmp_path / "out")])
    assert r.exit_code != 0 and "target must be 1..n_sheets (5), got 6" in " ".join(r.output.split())


class JobsSeen(Exception):
    """Raised instead of running a bench's episodes, once the jobs it was given were noted."""


@pytest.fixture
def perception_jobs(monkeypatch, tmp_path):
    """``jobs(note, *extra)``: ``note`` of each episode config that `bench perception --quick
    --perception learned EXTRA` would run, none of them run; or, for a refused command, its
    exit code and output (whitespace joined: rich wraps long lines)."""
    import rotipbot.experiments.system.runner as runner_module

    seen: list[set] = []
    notes: list = []

    def take_jobs(jobs, *a, **kw):
        seen.append({notes[-1](c) for kind, c in jobs if kind == "episode"})
        raise JobsSeen

    monkeypatch.setattr(runner_module, "run_jobs", take_jobs)

    def jobs(note, *extra: str):
        notes.append(note)
        base = ["bench", "perception", "--quick", "--perception", "learned", "--out", str(tmp_path)]
        r = runner.invoke(app, [*base, *extra])
        if isinstance(r.exception, JobsSeen):
            return seen.pop()
        return r.exit_code, " ".join(r.output.split())

    return jobs


def test_edge_conf_reaches_the_learned_episodes_only_and_a_bad_one_is_named(perception_jobs):
    assert perception_jobs(lambda c: (c.perception, c.edge_conf), "--edge-conf", "0.35") == {
        ("oracle", None),
        ("learned", 0.35),
    }
    code, said = perception_jobs(None, "--edge-conf", "1.5")
    assert code == 2 and "edge_conf is a detector score in (0, 1), got 1.5" in said


def test_the_physics_step_reaches_every_episode_of_a_bench_and_a_bad_one_is_named(perception_jobs):
    assert perception_jobs(lambda c: (c.perception, c.timestep), "--timestep", "0.001") == {
        ("oracle", 0.001),
        ("learned", 0.001),
    }
    code, said = perception_jobs(None, "--timestep", "0.5")
    assert code == 2 and "timestep must be a number of seconds in [1e-05, 0.01], got 0.5" in said


def test_bench_all_runs_its_episodes_at_the_given_physics_step(monkeypatch, tmp_path):
    import rotipbot.experiments.system.runner as runner_module

    steps: set = set()

    def take_jobs(jobs, *a, **kw):
        steps.update(c.timestep for _, c in jobs)  # Table II's trials first
        raise JobsSeen

    monkeypatch.setattr(runner_module, "run_jobs", take_jobs)
    r = runner.invoke(app, ["bench", "all", "--quick", "--timestep", "0.001", "--out", str(tmp_path)])
    assert isinstance(r.exception, JobsSeen) and steps == {0.001}


def test_materials_keep_only_their_episodes_and_a_bench_without_them_is_told_so(perception_jobs, tmp_path):
    assert perception_jobs(lambda c: (c.perception, c.material), "--materials", "coated, plastic") == {
        (p, m) for p in ("oracle", "learned") for m in ("coated", "plastic")
    }
    code, said = perception_jobs(None, "--materials", "cardboard")
    assert code == 2 and "unknown material 'cardboard'" in said
    code, said = perception_jobs(None, "--materials", "silk")
    assert (
        code == 2
        and "bench perception has no episodes of silk (its materials: coated, plastic, printer)" in said
    )
    r = runner.invoke(app, ["bench", "contact", "--quick", "--out", str(tmp_path), "--materials", "printer"])
    assert r.exit_code == 2 and "its trials are not per material" in " ".join(r.output.split())


def test_help_names_the_extras_to_install():
    """The help text is rich markup: an unescaped '[train]' would vanish from it."""
    r = runner.invoke(app, ["--help"], terminal_width=200)
    assert r.exit_code == 0
    assert "'.[train]'" in r.output and "'.[hardware]'" in r.output


def test_two_segmenters_of_one_name_keep_a_row_each(tmp_path, model):
    """A retrained copy has the shipped card's name; the bench names each by its file instead
    of letting one row replace the other."""
    import shutil

    from rotipbot.perception.learned import shipped_model
    from rotipbot.tactile import load_optics
    from rotipbot.tactile.datasets import SegmentationSetConfig, write_segmentation_set

    write_segmentation_set(
        model,
        load_optics(),
        tmp_path / "data",
        SegmentationSetConfig(base_images=3, augmentations=1, scenes=(("flat", 1.0),), seed=1),
    )
    copies = [tmp_path / name / "segmentation.onnx" for name in ("a", "b")]
    for copy in copies:
        copy.parent.mkdir()
        for suffix in (".onnx", ".json", ".npz"):
            shutil.copy(shipped_model().with_suffix(suffix), copy.with_suffix(suffix))
    args = ["bench", "segmentation", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "out")]
    r = runner.invoke(app, [*args, "--model", str(copies[0]), "--model", str(copies[1])])
    assert r.exit_code == 0, r.output
    rows = json.loads((tmp_path / "out" / "segmentation.json").read_text())["rows"]
    names = [row["segmenter"] for row in rows]
    assert len(set(names)) == 4 and all(str(c) in n for c, n in zip(copies, names[2:]))
    assert rows[2]["miou"] == rows[3]["miou"]  # the same weights score the same
