"""The report's verdict on each paper trend, on hand-made bench summaries."""

from rotipbot.experiments.system.report import markdown_report
from rotipbot.experiments.trends import paper_trends


def _squeeze(peaks, means, fed=(1, 1, 3, 4)):
    order = ["centre", "edge", "corner_edge", "corner"]
    by = lambda d: sorted(order, key=lambda k: -d[k])  # noqa: E731
    return {
        "max_force_n": dict(zip(order, peaks)),
        "mean_force_n": dict(zip(order, means)),
        "sheets_fed": dict(zip(order, fed)),
        "ordering_reproduced": by(dict(zip(order, peaks))) == order,
        "mean_ordering_reproduced": by(dict(zip(order, means))) == order,
    }


def _feeding(no_ca_pages, ca_pages, no_ca_fed):
    def v(pages, fed):
        return {"by_pages": {k: {"mean_s": s} for k, s in zip(("1-3", "4-6"), pages)}, "fed": fed}

    return {"variants": {"w/o CA": v(no_ca_pages, no_ca_fed), "w/ CA": v(ca_pages, [15])}}


def _ablation(rotipbot, tas, s, rigid):
    names = ("RoTipBot", "TAS (no CA)", "S (no TA, no CA)", "rigid tips")
    return {"variants": {n: {"sr": v} for n, v in zip(names, (rotipbot, tas, s, rigid))}}


def _grasp(printer, coated, plastic):
    return {
        "methods": {
            "RoTipBot": {
                m: {"0": {"sr": v}, "60": {"sr": v}}
                for m, v in zip(("printer", "coated", "plastic"), (printer, coated, plastic))
            }
        }
    }


def _verdicts(sections):
    return [(t.bench, t.reproduced) for t in paper_trends(sections)]


def test_the_paper_s_own_numbers_reproduce_every_trend():
    sections = {
        "squeeze": _squeeze([1.246, 0.753, 0.731, 0.419], [1.0, 0.6, 0.5, 0.3]),
        "ablation": _ablation(0.949, 0.637, 0.282, 0.0),
        "feeding": _feeding([1.14, 1.78], [0.98, 0.83], [6, 6, 6]),
        "grasp": _grasp(0.955, 0.92, 0.97),
    }
    assert all(r for _, r in _verdicts(sections))


def test_each_trend_fails_on_its_own():
    sections = {
        "squeeze": _squeeze(
            [2.735, 2.691, 2.715, 2.435], [2.05, 2.12, 1.83, 0.76], (2, 1, 2, 3)
        ),  # the strip model's forces
        "ablation": _ablation(1.0, 1.0, 1.0, 0.0),
        "feeding": _feeding([1.26, 1.29], [1.25, 1.29], [8]),
        "grasp": _grasp(1.0, 1.0, 1.0),  # coated is not the hardest
    }
    got = dict(((t.bench, t.claim), t.reproduced) for t in paper_trends(sections))
    # the forces fail, and the feeding trend too: the edge fed fewer than the centre
    assert [v for (b, _), v in got.items() if b == "squeeze"] == [False, False, False, False]
    # RoTipBot >= 0.90 holds, the gap does not, rigid tips 0 holds
    assert [v for (b, _), v in got.items() if b == "ablation"] == [True, False, True]
    # without CA nothing grows and 8 are fed; with CA the time holds
    assert [v for (b, _), v in got.items() if b == "feeding"] == [False, True]
    assert [v for (b, _), v in got.items() if b == "grasp"] == [False]


def test_no_ca_failing_beyond_six_sheets_counts_as_the_trend():
    sections = {"feeding": _feeding([1.2, 1.3], [1.2, 1.2], [6, 5])}
    assert [r for b, r in _verdicts(sections) if b == "feeding"] == [True, True]


def test_benches_not_run_are_said_so_and_the_report_shows_the_verdicts():
    assert {r for _, r in _verdicts({})} == {None}
    assert _verdicts({"grasp": _grasp(0.9, 0.5, 0.9)})[-1] == ("grasp", False)  # coated 0.50 < 0.85
    ablation = _ablation(0.95, 0.6, 0.3, 0.0)
    for v in ablation["variants"].values():  # what summarise_ablation adds besides the SR
        v.update(paper_sr=None, episodes=1, exact=0.0, over=0, under=0, counted_ahead=0, abort_kinds={})
    text = markdown_report({"ablation": ablation})
    assert "## The paper's trends" in text
    assert "| ablation | S and TAS at least 0.25 below RoTipBot | 0.95 / 0.60 / 0.30 / 0.00 |" in text
    assert "not run" in text and "**not reproduced**" not in text


def test_the_squeeze_trend_names_the_sheet_model_it_was_measured_on():
    s = _squeeze([1.0, 0.9, 0.8, 0.7], [1.0, 0.9, 0.8, 0.7])
    strip = [t for t in paper_trends({"squeeze": s}) if t.bench == "squeeze"]
    shell = [t for t in paper_trends({"squeeze": {**s, "sheet": "3d"}}) if t.bench == "squeeze"]
    assert strip[0].ours.endswith("N (strip)") and shell[0].ours.endswith("N (3-D sheet)")
    assert [t.reproduced for t in strip] == [t.reproduced for t in shell]
