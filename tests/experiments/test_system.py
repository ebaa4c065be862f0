import json
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from rotipbot.exceptions import InvalidInputError  # noqa: E402
from rotipbot.experiments.system.contact import contact_jobs  # noqa: E402
from rotipbot.experiments.system.runner import run_jobs, stored_results  # noqa: E402

JOBS = [("contact", ("vision", 3, 5.0)), ("contact", ("vision+force+tactile", 3, 5.0))]


def _strip(rs):
    return [
        {k: v for k, v in r.items() if k not in ("wall_s", "environment")} for r in rs
    ]  # how long and where it ran may differ


def test_resume_and_local_workers_give_identical_results(tmp_path):
    a = run_jobs(JOBS, tmp_path / "a", workers=1)
    files = sorted((tmp_path / "a" / "episodes").glob("*.json"))
    assert len(files) == 2
    # an interrupted bench resumes: a result on disk is reused, not recomputed
    stamp = json.loads(files[0].read_text())
    stamp["resumed"] = True
    files[0].write_text(json.dumps(stamp))
    again = run_jobs(JOBS, tmp_path / "a", workers=1)
    assert sum(r.get("resumed", False) for r in again) == 1
    b = run_jobs(JOBS, tmp_path / "b", workers=2)
    assert _strip(a) == _strip(b)
    # a truncated file and another job's result are moved aside by name and run again
    files[0].write_text(files[0].read_text()[:40])
    files[1].write_text(json.dumps({**json.loads(files[1].read_text()), "job": "0123456789abcdef"}))
    with pytest.warns(RuntimeWarning, match=files[0].name):
        assert stored_results(JOBS, tmp_path / "a") == ([], [])
    assert sorted(p.name for p in (tmp_path / "a" / "episodes" / "corrupt").glob("*.json")) == [
        f.name for f in files
    ]
    assert _strip(run_jobs(JOBS, tmp_path / "a", workers=1)) == _strip(a)


def test_results_of_an_earlier_version_are_summarised_as_such_and_never_resumed(tmp_path, monkeypatch):
    """A summary of stored episodes (--stored) takes each job's result from the newest
    results version stored and says which; a bench run never resumes from an older one."""
    from rotipbot.experiments.system import runner

    old = run_jobs(JOBS[:1], tmp_path, workers=1)
    monkeypatch.setattr(runner, "RESULTS_VERSION", runner.RESULTS_VERSION + 1)
    jobs, results = stored_results(JOBS, tmp_path)
    assert jobs == JOBS[:1] and results[0]["results_version"] == runner.RESULTS_VERSION - 1
    assert _strip([{k: v for k, v in results[0].items() if k != "results_version"}]) == _strip(old)
    stamp = next((tmp_path / "episodes").glob("*.json"))
    stamp.write_text(json.dumps({**json.loads(stamp.read_text()), "resumed": True}))
    again = run_jobs(JOBS, tmp_path, workers=1)
    assert not any(r.get("resumed") for r in again)  # the old result ran again under the new version
    jobs, results = stored_results(JOBS, tmp_path)
    assert jobs == JOBS and {r["results_version"] for r in results} == {runner.RESULTS_VERSION}


def test_learned_episodes_of_earlier_shipped_models_are_summarised_as_such_and_never_resumed(
    tmp_path, monkeypatch
):
    """Shipping other models (or perception code) makes every learned episode another job;
    a summary (--stored) still finds those of the earlier release and names it, the current
    release's episode first when both are stored, and an oracle job never takes one."""
    from rotipbot.experiments.system import runner
    from rotipbot.sim.episode import EpisodeConfig

    monkeypatch.setattr(runner, "EARLIER_PERCEPTION", (("0123456789abcdef", 3), ("fedcba9876543210", 2)))
    learned, oracle = ("episode", EpisodeConfig(perception="learned")), ("episode", EpisodeConfig())
    (tmp_path / "episodes").mkdir()
    for who in runner.EARLIER_PERCEPTION:  # both earlier releases ran the learned job
        key = runner._keys(*learned, (runner.RESULTS_VERSION,), who)[0]
        (tmp_path / "episodes" / f"{key}.json").write_text(json.dumps({"job": key, "ran_with": who[0]}))
        assert key != runner._key(*learned)  # a bench never resumes from it: its key is another
    jobs, results = stored_results([learned, oracle], tmp_path)
    assert jobs == [learned]
    assert results[0]["ran_with"] == "0123456789abcdef"  # the newest earlier release
    assert results[0]["perception_code"] == {"models": "0123456789abcdef", "perception_version": 3}
    key = runner._key(*learned)
    (tmp_path / "episodes" / f"{key}.json").write_text(json.dumps({"job": key, "ran_with": "current"}))
    _, results = stored_results([learned], tmp_path)
    assert results[0]["ran_with"] == "current" and "perception_code" not in results[0]


def test_a_stored_episode_whose_world_restarted_runs_again(tmp_path):
    """A result whose clock ran backwards (MuJoCo reset the world after an unstable step,
    before the cell ended such episodes by name) is not an episode: it is set aside by name."""
    from rotipbot.experiments.system.runner import read_stored

    path = tmp_path / "episodes" / "abc.json"
    path.parent.mkdir()
    good = {"job": "abc", "events": [{"t": 0.6}, {"t": 5.1}, {"t": 9.2}], "fed_at_s": [1.1, 1.9]}
    path.write_text(json.dumps(good))
    assert read_stored(path, "abc") == good
    for bad in (
        {**good, "fed_at_s": [1.1, 6.0, -0.7]},
        {**good, "events": [{"t": 5.1}, {"t": 0.2}]},
    ):
        path.write_text(json.dumps(bad))
        with pytest.warns(RuntimeWarning, match="restarted"):
            assert read_stored(path, "abc") is None
        assert (path.parent / "corrupt" / "abc.json").is_file() and not path.exists()


def test_a_bench_worker_ends_when_the_bench_is_killed(tmp_path):
    """A bench killed from outside (SIGTERM) takes its workers with it, instead of leaving
    them to run episodes nobody collects beside the next run."""
    import signal
    import subprocess
    import sys
    import time

    pidfile = tmp_path / "worker.pid"
    script = tmp_path / "bench.py"
    script.write_text(
        "import os, time\n"
        "from concurrent.futures import ProcessPoolExecutor\n"
        "from multiprocessing import get_context\n"
        "from rotipbot.experiments.system.runner import exit_with_parent\n"
        "def job(path):\n"
        "    open(path, 'w').write(str(os.getpid()))\n"
        "    time.sleep(120)\n"
        "if __name__ == '__main__':\n"
        "    pool = ProcessPoolExecutor(1, mp_context=get_context('spawn'),\n"
        "                               initializer=exit_with_parent, initargs=(os.getpid(), 0.1))\n"
        f"    pool.submit(job, {str(pidfile)!r})\n"
        "    time.sleep(120)\n"
    )
    bench = subprocess.Popen([sys.executable, str(script)])

    def alive(pid: int) -> bool:
        try:
            status = open(f"/proc/{pid}/status").read()
        except FileNotFoundError:
            return False
        return "State:\tZ" not in status  # a zombie has ended; only its entry is left

    try:
        t_end = time.monotonic() + 60
        while not pidfile.exists() or not pidfile.read_text():
            assert time.monotonic() < t_end, "the worker never started its job"
            time.sleep(0.1)
        worker = int(pidfile.read_text())
        assert alive(worker)
        bench.send_signal(signal.SIGTERM)
        bench.wait(10)
        t_end = time.monotonic() + 10
        while alive(worker) and time.monotonic() < t_end:
            time.sleep(0.1)
        assert not alive(worker), "the worker outlived its bench"
    finally:
        bench.kill()


def test_ray_backend_matches_local(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, ignore_reinit_error=True, log_to_driver=False)
    try:
        local = run_jobs(JOBS[:1], tmp_path / "local")
        remote = run_jobs(JOBS[:1], tmp_path / "ray", backend="ray")
    finally:
        ray.shutdown()
    assert _strip(local) == _strip(remote)


def test_quick_contact_bench_has_every_method():
    methods = {cfg[0] for _, cfg in contact_jobs(quick=True)}
    assert methods == {"vision", "vision+force (WA)", "vision+force", "vision+force+tactile"}


def test_perception_bench_pairs_the_same_episodes_and_scores_them():
    from rotipbot.experiments.system.perception import perception_jobs, summarise_perception
    from rotipbot.sim.episode import PERCEPTIONS

    jobs = perception_jobs(quick=True)
    cells = [
        sorted((c.material, c.seed, c.n_sheets, c.target) for _, c in jobs if c.perception == p)
        for p in PERCEPTIONS
    ]
    assert all(c == cells[0] for c in cells) and len(cells[0]) == 3, "every perception sees the same episodes"
    target = jobs[0][1].target
    grasped = [target, target + 1, target, target, target, target - 1, target, target, target]
    results = [
        {
            "success_rate": 1 - abs(g - target) / target,
            "grasped": g,
            "counted": target,
            "ppm": 10.0,
            "aborted": None,
            "fed_at_s": [0.0] * g,
            "wall_s": 2.0,
            "robot_time_s": 1.0,
        }
        for g in grasped
    ]
    s = summarise_perception(jobs, results)["perception"]
    by = {(c.perception, c.material): g for (_, c), g in zip(jobs, grasped)}
    for (p, m), g in by.items():
        assert (
            s[p][m]["exact"] == float(g == target)
            and s[p][m]["fed"] == [g]
            and s[p][m]["wall_per_robot_s"] == 2.0
        )


def test_perception_bench_tells_sheets_fed_together_from_missed_ones():
    """Two sheets whose ends pass the tip 10 ms apart lie 0.2 mm apart at 90 deg/s, inside
    the counter's merge radius: the report puts that miss on the feed (both sheets of the
    pair were fed two at a time). One 0.5 s behind the sheet before lies 10 mm behind it: a
    missed count is the perception's."""
    from rotipbot.experiments.system.perception import (
        perception_jobs,
        summarise_perception,
        together_within_s,
    )
    from rotipbot.experiments.system.report import markdown_report

    jobs = [j for j in perception_jobs(quick=True, perception="learned") if j[1].perception == "learned"]
    cfg = jobs[0][1]
    within = together_within_s(cfg)
    assert 0.1 < within < 0.16  # 2.5 mm at 90 deg/s on a tip of about 12 mm radius
    fed = [0.9 * k for k in range(cfg.target)]
    doubled = sorted([*fed, fed[2] + 0.01])  # one sheet dragged along with the third
    late = sorted([*fed, fed[2] + 0.5])  # one sheet that follows the third half a second later
    results = [
        {
            "success_rate": 0.8,
            "grasped": cfg.target + 1,
            "counted": cfg.target,
            "ppm": 10.0,
            "aborted": None,
            "fed_at_s": f,
            "wall_s": 2.0,
            "robot_time_s": 1.0,
        }
        for f in (doubled, late, fed)
    ]
    s = summarise_perception(jobs, results)
    assert [s["perception"]["learned"][m]["together"] for m in ("printer", "coated", "plastic")] == [
        [2],
        [0],
        [0],
    ]
    report = markdown_report({"perception": s})
    assert "| learned | printer |" in report
    printer = next(line for line in report.splitlines() if line.startswith("| learned | printer |"))
    coated = next(line for line in report.splitlines() if line.startswith("| learned | coated |"))
    assert "1 sheet(s) fed but not counted, 1 of them fed two or more at a time" in printer
    assert "1 sheet(s) fed but not counted |" in coated


def test_summaries_say_why_an_sr_is_below_one():
    """Exact grasps and counts that ran ahead of the sheets fed, from the episodes' ground truth."""
    from rotipbot.experiments.system.ablation import ABLATIONS, ablation_jobs, summarise_ablation
    from rotipbot.experiments.system.grasp import grasp_jobs, summarise_grasp

    def result(counted, grasped, aborted=None, target=8):
        return {
            "success_rate": 1 - abs(grasped - target) / target,
            "ppm": 10.0,
            "counted": counted,
            "grasped": grasped,
            "target": target,
            "aborted": aborted,
        }

    tip, strategy = ABLATIONS["RoTipBot"]
    jobs = [
        j for j in ablation_jobs(quick=True) if (j[1].tip, j[1].strategy) == (tip, strategy)
    ]  # two episodes of 8 sheets
    assert len(jobs) == 2
    v = summarise_ablation(jobs, [result(8, 8), result(8, 6)])["variants"]["RoTipBot"]
    assert (v["sr"], v["exact"], v["counted_ahead"], v["aborts"]) == (0.875, 0.5, 1, [])
    v = summarise_ablation(jobs, [result(8, 7, aborted={"phase": "feed", "reason": "x"}), result(8, 8)])[
        "variants"
    ]["RoTipBot"]
    assert (v["exact"], v["counted_ahead"], len(v["aborts"])) == (
        0.5,
        0,
        1,
    )  # an aborted episode was not stopped by its count
    v = summarise_ablation(
        jobs,
        [
            result(8, 9),
            result(
                3,
                3,
                aborted={
                    "phase": "feed",
                    "reason": "only 3 of 8 sheets counted before the feed timeout (20.0 s)",
                },
            ),
        ],
    )["variants"]["RoTipBot"]
    assert (v["over"], v["under"], v["abort_kinds"]) == (
        1,
        0,
        {"only # of # sheets counted before the feed timeout (# s)": 1},
    )
    jobs = grasp_jobs(quick=True)[:1]
    cell = summarise_grasp(jobs, [result(3, 2, target=3)])["methods"]["RoTipBot"][jobs[0][1].material]["0"]
    assert (cell["exact"], cell["counted_ahead"], cell["episodes"], cell["under"]) == (0.0, 1, 1, 1)
    total = summarise_grasp(jobs, [result(3, 2, target=3)])["totals"]["RoTipBot"]
    assert (total["episodes"], total["under"]) == (1, 1)


def test_benches_run_repetition_by_repetition():
    """A bench stopped early has run every cell of its table about equally often."""
    from rotipbot.experiments.system import BENCHES

    for make in (bench.jobs for bench in BENCHES.values()):
        jobs = make(quick=False)
        seeds = [cfg[1] if kind == "contact" else cfg.seed for kind, cfg in jobs]
        assert seeds == sorted(seeds) and len(set(seeds)) > 1, make.__name__
        first = [j for j, s in zip(jobs, seeds) if s == seeds[0]]
        assert len(jobs) == len(first) * len(set(seeds)), f"{make.__name__}: every repetition runs every cell"


def test_fewer_repetitions_are_the_first_ones_and_their_episodes_are_reused(tmp_path):
    """--reps 5 runs seeds 0-4 of every cell; a later full run finds those five stored."""
    from rotipbot.experiments.system import BENCHES
    from rotipbot.experiments.system.runner import repetitions

    for name, bench in BENCHES.items():
        full = bench.jobs(quick=False, seed=3)
        seeds = sorted({cfg[1] if kind == "contact" else cfg.seed for kind, cfg in full})
        few = bench.jobs(quick=False, seed=3, reps=2)
        assert few == full[: len(few)], name
        assert len(few) * len(seeds) == len(full) * 2, name
        one = bench.jobs(quick=True, reps=1)
        assert one and one == bench.jobs(quick=True)[: len(one)], name
    for bad in (0, -1, 2.5, True):
        with pytest.raises(InvalidInputError, match="repetitions"):
            repetitions(bad, 10)
    jobs = BENCHES["contact"].jobs(quick=True, reps=1)[:1]
    run_jobs(jobs, tmp_path, workers=1)
    assert stored_results(BENCHES["contact"].jobs(quick=True, reps=3), tmp_path)[0] == jobs


def test_learned_episodes_are_keyed_by_the_models_they_ran_with(tmp_path, monkeypatch):
    """A stored learned episode answers only for the models it ran with: new shipped models
    are new jobs, while oracle episodes (no models) keep their results."""
    from rotipbot.experiments.system import runner
    from rotipbot.sim.episode import EpisodeConfig

    learned, oracle = EpisodeConfig(perception="learned"), EpisodeConfig(perception="oracle")
    before = (
        runner._result_path(tmp_path, ("episode", learned)),
        runner._result_path(tmp_path, ("episode", oracle)),
    )
    monkeypatch.setattr(runner, "learned_models_digest", lambda: "another model")
    after = (
        runner._result_path(tmp_path, ("episode", learned)),
        runner._result_path(tmp_path, ("episode", oracle)),
    )
    assert before[0] != after[0] and before[1] == after[1]
    monkeypatch.setattr(runner, "PERCEPTION_VERSION", runner.PERCEPTION_VERSION + 1)  # new code around them
    again = (
        runner._result_path(tmp_path, ("episode", learned)),
        runner._result_path(tmp_path, ("episode", oracle)),
    )
    assert again[0] != after[0] and again[1] == after[1]


def test_episodes_without_tactile_adjustment_are_keyed_by_their_press(tmp_path, monkeypatch):
    """The untactile press changed what "S" does: its stored episodes are new jobs, while
    every episode with the tactile adjustment keeps its key."""
    from rotipbot.control.episode import Strategy
    from rotipbot.experiments.system import runner
    from rotipbot.sim.episode import EpisodeConfig

    s, full = EpisodeConfig(strategy=Strategy(tactile_adjustment=False)), EpisodeConfig()
    before = [runner._result_path(tmp_path, ("episode", c)) for c in (s, full)]
    monkeypatch.setattr(runner, "UNTACTILE_PRESS_VERSION", runner.UNTACTILE_PRESS_VERSION + 1)
    after = [runner._result_path(tmp_path, ("episode", c)) for c in (s, full)]
    assert before[0] != after[0] and before[1] == after[1]


def test_a_learned_episode_with_another_sheet_end_finder_is_another_job(tmp_path):
    """``EpisodeConfig.edges`` names the finder's file; its bytes are part of the job's key, and
    it is refused where no learned edges are used."""
    from rotipbot.exceptions import InvalidInputError
    from rotipbot.experiments.system import runner
    from rotipbot.sim.episode import EpisodeConfig

    model = tmp_path / "ends.onnx"
    model.write_bytes(b"one model")
    shipped = runner._result_path(tmp_path, ("episode", EpisodeConfig(perception="learned")))
    first = runner._result_path(tmp_path, ("episode", EpisodeConfig(perception="learned", edges=str(model))))
    model.write_bytes(b"retrained")
    second = runner._result_path(tmp_path, ("episode", EpisodeConfig(perception="learned", edges=str(model))))
    assert len({shipped, first, second}) == 3
    with pytest.raises(InvalidInputError, match="for learned perception"):
        EpisodeConfig(perception="oracle", edges=str(model))
    with pytest.raises(InvalidInputError, match="no sheet-end model"):
        EpisodeConfig(perception="learned", edges=str(tmp_path / "missing.onnx"))


def test_a_learned_episode_with_another_contact_segmenter_is_another_job(tmp_path):
    """``EpisodeConfig.segmenter`` keys the job by the file's contents, leaves the shipped
    episodes' keys alone, and is for learned contact (``learned``, ``learned-contact``) only."""
    from rotipbot.experiments.system import runner
    from rotipbot.sim.episode import EpisodeConfig

    model = tmp_path / "seg.onnx"
    model.write_bytes(b"one segmenter")
    assert "segmenter" not in EpisodeConfig().to_dict()
    shipped = runner._result_path(tmp_path, ("episode", EpisodeConfig(perception="learned")))
    cfg = lambda p: EpisodeConfig(perception=p, segmenter=str(model))  # noqa: E731
    first = runner._result_path(tmp_path, ("episode", cfg("learned")))
    mixed = runner._result_path(tmp_path, ("episode", cfg("learned-contact")))
    model.write_bytes(b"retrained")
    second = runner._result_path(tmp_path, ("episode", cfg("learned")))
    assert len({shipped, first, second, mixed}) == 4
    with pytest.raises(InvalidInputError, match="segmenter .* is for learned perception"):
        EpisodeConfig(perception="oracle", segmenter=str(model))
    with pytest.raises(InvalidInputError, match="no contact-segmentation model"):
        EpisodeConfig(perception="learned", segmenter=str(tmp_path / "missing.onnx"))


def test_a_learned_episode_at_another_detector_threshold_is_another_job(tmp_path):
    """``EpisodeConfig.edge_conf`` keys the job when given and leaves the shipped episodes'
    keys as they were when not; it is a score, for learned perception only."""
    from rotipbot.experiments.system import runner
    from rotipbot.sim.episode import EpisodeConfig

    key = lambda **kw: runner._result_path(tmp_path, ("episode", EpisodeConfig(perception="learned", **kw)))  # noqa: E731
    assert "edge_conf" not in EpisodeConfig().to_dict()
    assert len({key(), key(edge_conf=0.35), key(edge_conf=0.4)}) == 3
    for bad in (0.0, 1.0, float("nan")):
        with pytest.raises(InvalidInputError, match="edge_conf is a detector score"):
            EpisodeConfig(perception="learned", edge_conf=bad)
    with pytest.raises(InvalidInputError, match="edge_conf is for learned perception"):
        EpisodeConfig(perception="learned-contact", edge_conf=0.3)


def test_an_episode_at_another_physics_step_is_another_job_run_at_that_step(tmp_path):
    """``EpisodeConfig.timestep`` keys the job (the cell's default step too), leaves a 1 ms
    episode's key as the stored ones have it, reaches the cell's MuJoCo model, and is refused
    outside the cell's range."""
    from rotipbot.experiments.system import runner
    from rotipbot.sim.cell import DEFAULT_TIMESTEP, CellConfig
    from rotipbot.sim.episode import DEFAULT_PERCEPTION, ContactTrial, EpisodeConfig, build_episode

    key = lambda **kw: runner._result_path(tmp_path, ("episode", EpisodeConfig(**kw)))  # noqa: E731
    assert EpisodeConfig().timestep == CellConfig().timestep == DEFAULT_TIMESTEP == 0.0005
    assert EpisodeConfig().to_dict()["timestep"] == 0.0005
    assert "timestep" not in EpisodeConfig(timestep=0.001).to_dict()
    assert key() == key(timestep=0.0005)
    assert len({key(), key(timestep=0.001), key(timestep=0.00025)}) == 3
    assert ContactTrial("vision", 3, timestep=0.001).key_fields() == ["vision", 3, 5.0, 5, DEFAULT_PERCEPTION]
    assert ContactTrial("vision", 3).key_fields()[-1] == 0.0005
    for step in (0.001, 0.00025):
        rig, _, _ = build_episode(EpisodeConfig(n_sheets=2, target=1, timestep=step))
        try:
            assert rig.cell.model.opt.timestep == step
        finally:
            rig.close()
    for bad in (0.0, 0.02, float("nan"), True, "1ms", None):
        with pytest.raises(InvalidInputError, match="timestep must be a number of seconds"):
            EpisodeConfig(timestep=bad)


def test_the_perception_report_says_why_each_material_missed():
    from rotipbot.experiments.system.report import markdown_report

    row = {
        "sr": 0.8,
        "exact": 0.0,
        "ppm": 20.0,
        "episodes": 2,
        "aborts": [{"phase": "feed", "reason": "only 4 of 5 sheets counted before the feed timeout"}],
        "fed": [6, 8],
        "counted": [5, 4],
        "grasped": [6, 0],
        "wall_per_robot_s": 10.0,
        "press_error_N": [0.4],
    }
    good = {**row, "aborts": [], "fed": [5, 4], "counted": [5, 5], "grasped": [5, 4]}
    text = markdown_report(
        {"perception": {"perception": {"learned": {"coated": row, "printer": good}}, "target": 5}}
    )
    coated = next(line for line in text.splitlines() if line.startswith("| learned | coated"))
    assert "5 sheet(s) fed but not counted" in coated and "feed timeout" in coated  # 1 + 4 behind
    printer = next(line for line in text.splitlines() if line.startswith("| learned | printer"))
    assert "1 count(s) without a sheet" in printer and "fed but not counted" not in printer


def test_the_report_says_which_sheet_end_finder_threshold_and_materials_the_learned_episodes_used():
    from rotipbot.experiments.system.report import markdown_report

    env = {
        "commit": "abc1234",
        "time": "2026-12-22T00:00:00Z",
        "machine": "x86_64, 2 cores, Linux",
        "versions": {"rotipbot": "0.1.0", "mujoco": "4.1.0", "onnxruntime": "1.32.0"},
    }
    made = {"environment": env, "perception_mode": "oracle and learned"}
    plain = markdown_report({"unknown": made})
    tuned = markdown_report({"unknown": {**made, "edge_conf": 0.35, "edges": "/m/ends.onnx"}})
    assert "| unknown | oracle and learned | " in plain and "threshold" not in plain
    assert "| unknown | oracle and learned; sheet ends: ends.onnx; detector threshold 0.35 | " in tuned
    some = markdown_report(
        {"unknown": {**made, "only_materials": "coated", "environment": {**env, "cpu": "AMD EPYC"}}}
    )
    assert "| unknown | oracle and learned; only coated | " in some
    assert (
        "| x86_64, 2 cores, Linux, AMD EPYC | " in some and "Linux | " in plain
    )  # the CPU where it was recorded


def test_other_models_go_only_where_the_episodes_perception_uses_them(tmp_path):
    from rotipbot.sim.episode import EpisodeConfig

    model = tmp_path / "m.onnx"
    model.write_bytes(b"a model")
    given = dict(segmenter=str(model), edges=str(model), edge_conf=0.3)
    oracle = EpisodeConfig(perception="oracle")
    assert oracle.with_models(**given) is oracle
    mixed = EpisodeConfig(perception="learned-contact").with_models(**given)
    assert (mixed.segmenter, mixed.edges, mixed.edge_conf) == (str(model), None, None)
    learned = EpisodeConfig(perception="learned").with_models(**given)
    assert (learned.segmenter, learned.edges, learned.edge_conf) == (str(model), str(model), 0.3)
    assert EpisodeConfig(perception="learned").with_models(segmenter=None) == EpisodeConfig(
        perception="learned"
    )
