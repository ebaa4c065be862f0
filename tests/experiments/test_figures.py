import cv2
import numpy as np
import pytest

from rotipbot.experiments.figures import grouped_bars, pyplot
from rotipbot.experiments.system import BENCHES


def test_grouped_bars_draw_each_value_and_its_reference():
    plt = pyplot()
    fig, ax = plt.subplots()
    grouped_bars(
        ax,
        ["a", "b", "c"],
        {"ours": [0.5, np.nan, 1.0], "other": [0.2, 0.3, 0.4]},
        {"ours": [0.9, 0.8, None]},
    )
    heights = sorted(round(p.get_height(), 6) for p in ax.patches)
    assert heights == [0.2, 0.3, 0.4, 0.5, 1.0], "one bar per finite value, NaN drawn as no bar"
    lines = ax.collections[0].get_segments()
    assert sorted(seg[0, 1] for seg in lines) == pytest.approx([0.8, 0.9]), (
        "a reference line per given paper value"
    )
    bar = next(p for p in ax.patches if p.get_height() == 0.5)  # group a, ours
    line = next(seg for seg in lines if seg[0, 1] == pytest.approx(0.9))
    assert line[:, 0].mean() == pytest.approx(bar.get_x() + bar.get_width() / 2), "the line sits on its bar"
    assert [h.get_label() for h in ax.get_legend().legend_handles] == ["ours", "other", "paper"]
    with pytest.raises(ValueError, match="series 'other'"):
        grouped_bars(ax, ["a"], {"other": [0.1, 0.2]})
    plt.close(fig)


def _res(grasped, target):
    return {
        "success_rate": 1 - abs(grasped - target) / target,
        "ppm": 12.0,
        "counted": target,
        "grasped": grasped,
        "target": target,
        "aborted": None,
        "one_finger": True,
        "two_finger": grasped == target,
        "fed_at_s": [0.0] * grasped,
        "wall_s": 2.0,
        "robot_time_s": 1.0,
    }


@pytest.mark.parametrize("name", ["contact", "grasp", "ablation", "fabrics", "perception"])
def test_every_system_bench_writes_its_figure(tmp_path, name):
    bench = BENCHES[name]
    jobs = bench.jobs(True)
    results = [
        _res(c.target - (k % 2), c.target) if kind == "episode" else _res(1, 1)
        for k, (kind, c) in enumerate(jobs)
    ]
    summary = bench.summarise(jobs, results)
    path = bench.plot(summary, tmp_path / f"{name}.png")
    img = cv2.imread(str(path))
    assert img is not None and img.shape[0] > 300 and img.shape[1] > 500
