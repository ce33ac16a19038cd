"""Every figure function on a synthetic ledger with known quartiles: the
plotted medians and Q1-Q3 bars are read back from the artists and compared."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.colors import to_rgba
from matplotlib.container import ErrorbarContainer
from matplotlib.figure import Figure

from analysis import figures
from analysis.load import arch_label, load
from analysis.stats import quartiles

try:
    from .test_analysis_ledger import OFFSETS, TOPOLOGIES, base_score, n_params, synthetic_grid, write_ledger
except ImportError:
    from test_analysis_ledger import OFFSETS, TOPOLOGIES, base_score, n_params, synthetic_grid, write_ledger

TOPO_BY_ARCH = {arch_label(t): t for t in TOPOLOGIES + ([512], [512, 512])}


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    rows = (synthetic_grid("cartpole", updates=5)
            + synthetic_grid("tracking", nets=("sg", "lsg"), updates=3)
            + synthetic_grid("ant_v4", nets=("snn", "popsan"), topologies=([512], [512, 512])))
    path = write_ledger(tmp_path_factory.mktemp("ledger"), rows)
    return load(path)


def _panels(fig: Figure):
    """Per panel title: list of (layers label, colour, xs, medians, q1s, q3s)."""
    out = {}
    for ax in fig.axes:
        rows = []
        for c in ax.containers:
            assert isinstance(c, ErrorbarContainer)
            data_line, _caps, (bars,) = c.lines
            segs = bars.get_segments()
            rows.append(dict(label=c.get_label(), colour=data_line.get_color(),
                             x=np.asarray(data_line.get_xdata(), float),
                             median=np.asarray(data_line.get_ydata(), float),
                             q1=np.array([s[:, 1].min() for s in segs]),
                             q3=np.array([s[:, 1].max() for s in segs])))
        out[ax.get_title()] = (ax, rows)
    return out


def _expected(task, net, arch):
    v = base_score(net, TOPO_BY_ARCH[arch]) + OFFSETS
    return quartiles(1.0 / v if task == "tracking" else v)


def test_score_vs_architecture(sweep):
    fig = figures.score_vs_architecture(sweep.runs, "cartpole")
    assert isinstance(fig, Figure)
    panels = _panels(fig)
    assert list(panels) == ["ANN", "SNN"]  # ANN left, SNN right
    for net, (ax, rows) in zip(("ann", "snn"), panels.values()):
        ticks = [t.get_text() for t in ax.get_xticklabels()]
        assert ticks == ["[8] * 1", "[8] * 2", "[8] * 4", "[64] * 1", "[64] * 2", "[64] * 4"]
        assert sorted(r["label"] for r in rows) == ["1 layer", "2 layers", "4 layers"]
        seen = 0
        for r in rows:
            for x, med, q1, q3 in zip(r["x"], r["median"], r["q1"], r["q3"]):
                e_q1, e_med, e_q3 = _expected("cartpole", net, ticks[int(x)])
                assert (med, q1, q3) == (e_med, e_q1, e_q3)
                seen += 1
        assert seen == 6


def test_score_vs_params_colours_and_log_x(sweep):
    fig = figures.score_vs_params(sweep.runs, "cartpole")
    colours = {"1 layer": "tab:green", "2 layers": "tab:blue", "4 layers": "tab:purple"}
    for net, (ax, rows) in zip(("ann", "snn"), _panels(fig).values()):
        assert ax.get_xscale() == "log"
        for r in rows:
            assert to_rgba(r["colour"]) == to_rgba(colours[r["label"]])
            layers = int(r["label"].split()[0])
            for x, med, q1, q3 in zip(r["x"], r["median"], r["q1"], r["q3"]):
                topo = next(t for t in TOPOLOGIES if len(t) == layers and n_params(t) == x)
                e_q1, e_med, e_q3 = _expected("cartpole", net, arch_label(topo))
                assert (med, q1, q3) == (e_med, e_q1, e_q3)


def test_tracking_loss_vs_params(sweep):
    fig = figures.tracking_loss_vs_params(sweep.runs)
    panels = _panels(fig)
    assert list(panels) == ["SG", "LSG"]
    assert "loss" in fig.axes[0].get_ylabel()
    for net, (ax, rows) in zip(("sg", "lsg"), panels.values()):
        assert ax.get_xscale() == "log"
        n = 0
        for r in rows:
            layers = int(r["label"].split()[0])
            for x, med, q1, q3 in zip(r["x"], r["median"], r["q1"], r["q3"]):
                topo = next(t for t in TOPOLOGIES if len(t) == layers and n_params(t) == x)
                np.testing.assert_allclose((q1, med, q3), _expected("tracking", net, arch_label(topo)))
                n += 1
        assert n == 6


def test_popsan_boxplots(sweep):
    fig = figures.popsan_boxplots(sweep.runs, "ant_v4")
    # paper's order, 2 layers left and 1 layer right, then the cross-depth panel
    assert [ax.get_title() for ax in fig.axes] == ["2 layers", "1 layer", "cross-depth: 1 vs 2 layers"]
    for ax, (mine, theirs) in zip(fig.axes, (([512] * 2, [512] * 2), ([512], [512]), ([512], [512] * 2))):
        ours = base_score("snn", mine) + OFFSETS
        base = base_score("popsan", theirs) + OFFSETS
        medians = [line.get_ydata()[0] for line in ax.lines if line.get_gid() == "median"]
        assert medians == [np.median(ours), np.median(base)]
        boxes = [p.get_path().vertices[:, 1] for p in ax.patches]
        assert [(b.min(), b.max()) for b in boxes] == [quartiles(ours)[::2], quartiles(base)[::2]]
        colours = [p.get_facecolor()[:3] for p in ax.patches]
        assert colours == [to_rgba("tab:green")[:3], to_rgba("tab:red")[:3]]
        label = ax.get_xticklabels()[1].get_text()
        ratio = np.median(ours) / np.median(base)
        assert f"ratio {ratio:.2f}x [" in label and f"diff {np.median(ours) - np.median(base):+.0f} [" in label


def test_popsan_boxplots_second_arm(sweep):
    runs = sweep.runs
    arm = runs[(runs["task"] == "ant_v4") & (runs["net"] == "popsan")].assign(net="popsan_own_ppo")
    fig = figures.popsan_boxplots(pd.concat([runs, arm], ignore_index=True), "ant_v4")
    for ax in fig.axes:
        labels = [t.get_text().split("\n")[0] for t in ax.get_xticklabels()]
        assert labels == ["SNN", "PopSAN", "PopSAN (own ppo)"]
        assert [p.get_facecolor()[:3] for p in ax.patches][2] == to_rgba("tab:orange")[:3]


def test_learning_curves(sweep):
    fig = figures.learning_curves(sweep.curves, sweep.runs, "cartpole", top=2)
    assert [ax.get_title() for ax in fig.axes] == ["ANN: best 2 by median", "SNN: best 2 by median"]
    updates = 5
    for ax, net, best in zip(fig.axes, ("ann", "snn"), (["[64] * 4", "[64] * 2"],
                                                       ["[64] * 1", "[64] * 2"])):
        lines = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
        assert [line.get_label() for line in lines] == best
        # the layer colours of Fig. 4-7, and each cell's final evaluation marked at the end
        assert [ln.get_color() for ln in lines] == [figures.layer_colour(TOPO_BY_ARCH[a].__len__()) for a in best]
        markers = [ln for ln in ax.get_lines() if ln.get_label().startswith("_") and ln.get_marker() == "o"]
        assert [float(m.get_ydata()[0]) for m in markers] == [
            float(np.median(base_score(net, TOPO_BY_ARCH[a]) + OFFSETS)) for a in best]
        bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
        assert len(bands) == 2
        for line, band in zip(lines, bands):
            final = base_score(net, TOPO_BY_ARCH[line.get_label()]) + OFFSETS
            per_step = np.array([quartiles(final * (s + 1) / updates) for s in range(updates)])
            np.testing.assert_allclose(line.get_xdata(), np.arange(updates))
            np.testing.assert_allclose(line.get_ydata(), per_step[:, 1])
            ys = band.get_paths()[0].vertices[:, 1]
            np.testing.assert_allclose([ys.min(), ys.max()], [per_step[:, 0].min(), per_step[:, 2].max()])


def test_tracking_learning_curves_on_a_log_loss_axis(sweep):
    """The loss falls over two decades: on a linear axis every arm's final
    loss (0.04-0.16 in tracking_arms) was one flat line at the bottom."""
    fig = figures.learning_curves(sweep.curves, sweep.runs, "tracking", zero_loss=3.7)
    panels = [ax for ax in fig.axes if ax.has_data()]
    assert len(panels) == 2 and all(ax.get_yscale() == "log" for ax in panels)
    assert panels[0].get_ylabel() == "validation loss"
    for ax in panels:
        refs = [ln for ln in ax.get_lines() if list(ln.get_ydata()) == [3.7, 3.7]]
        assert len(refs) == 1 and "predict 0" in refs[0].get_label()
        low, high = ax.get_ylim()
        curves = [ln for ln in ax.get_lines() if ln not in refs]
        assert curves and all(low <= min(ln.get_ydata()) and max(ln.get_ydata()) <= high for ln in curves)
    assert _layout_problems(fig) == []


def test_figures_without_data_do_not_fail(sweep):
    empty = sweep.runs.iloc[:0]
    for fig in (figures.score_vs_architecture(empty, "cartpole"),
                figures.score_vs_params(sweep.runs, "ant"),
                figures.popsan_boxplots(sweep.runs, "cartpole"),
                figures.learning_curves(sweep.curves.iloc[:0], sweep.runs, "cartpole")):
        assert isinstance(fig, Figure) and fig.axes[0].texts


def test_fig7_log_loss_axis_with_the_predict_zero_reference(sweep):
    fig = figures.tracking_loss_vs_params(sweep.runs, "tracking", ("sg", "lsg"), zero_loss=3.7)
    panels = [ax for ax in fig.axes if ax.has_data()]
    assert panels and all(ax.get_yscale() == "log" for ax in panels)
    for ax in panels:
        refs = [ln for ln in ax.get_lines() if list(ln.get_ydata()) == [3.7, 3.7]]
        assert len(refs) == 1 and "predict 0" in refs[0].get_label()


def _drawn(fig: Figure):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _tick_labels_in_view(ax, axis: str) -> list:
    """The non-empty major tick labels that are drawn: those inside the axis's
    limits (the locator also places ticks beyond them, which are not drawn)."""
    i, labels = (0, ax.get_xticklabels()) if axis == "x" else (1, ax.get_yticklabels())
    low, high = sorted(ax.get_xlim() if axis == "x" else ax.get_ylim())
    return [t for t in labels if t.get_text() and low <= t.get_position()[i] <= high]


def _labels_in_view(ax, axis: str) -> list[tuple[float, str]]:
    """(position, text) of :func:`_tick_labels_in_view`."""
    i = 0 if axis == "x" else 1
    return [(t.get_position()[i], t.get_text()) for t in _tick_labels_in_view(ax, axis)]


def _texts_overlap(boxes) -> bool:
    return any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])


def _layout_problems(fig: Figure) -> list[str]:
    """What a reader would trip over: overlapping panel titles or tick labels, a
    legend over a panel or over a tick label, axis label or figure label."""
    r = _drawn(fig)
    problems = []
    texts = [t for t in (fig._supxlabel, fig._supylabel, fig._suptitle) if t is not None]
    legends = list(fig.legends)
    if _texts_overlap([ax.title.get_window_extent(r) for ax in fig.axes if ax.get_title()]):
        problems.append("panel titles overlap")
    for ax in fig.axes:
        for name in ("x", "y"):
            boxes = [t.get_window_extent(r) for t in _tick_labels_in_view(ax, name) if t.get_visible()]
            if _texts_overlap(boxes):
                problems.append(f"{ax.get_title()}: {name} tick labels overlap")
        texts += _tick_labels_in_view(ax, "x") + _tick_labels_in_view(ax, "y")
        texts += [ax.xaxis.label, ax.yaxis.label]
        if ax.get_legend() is not None:
            legends.append(ax.get_legend())
    for legend in legends:
        box = legend.get_window_extent(r)
        if any(box.overlaps(t.get_window_extent(r)) for t in texts if t.get_text()):
            problems.append(f"legend {[t.get_text() for t in legend.get_texts()][:2]} covers a label")
        if any(box.overlaps(ax.get_window_extent(r)) for ax in fig.axes):
            problems.append(f"legend {[t.get_text() for t in legend.get_texts()][:2]} covers a panel")
    return problems


def test_figures_have_no_overlapping_labels_or_legends(sweep):
    for fig in (figures.score_vs_architecture(sweep.runs, "cartpole"),
                figures.score_vs_params(sweep.runs, "cartpole"),
                figures.tracking_loss_vs_params(sweep.runs, "tracking", ("sg", "lsg"), zero_loss=3.7),
                figures.learning_curves(sweep.curves, sweep.runs, "cartpole"),
                figures.popsan_boxplots(sweep.runs, "ant_v4")):
        assert _layout_problems(fig) == [], fig.texts[0].get_text() if fig.texts else fig


def test_one_legend_for_the_layer_colours(sweep):
    fig = figures.score_vs_params(sweep.runs, "cartpole")
    assert all(ax.get_legend() is None for ax in fig.axes)
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == ["1 layer", "2 layers", "4 layers"]
    fig = figures.tracking_loss_vs_params(sweep.runs, "tracking", ("sg", "lsg"), zero_loss=3.7)
    assert [t.get_text() for t in fig.legends[0].get_texts()][-1] == "predict 0 (3.70)"


def test_log_loss_axis_under_a_decade_is_labelled(sweep):
    """The default log locator labels only powers of ten: a loss axis spanning
    less than a decade had no number on it at all."""
    fig = figures.tracking_loss_vs_params(sweep.runs, "tracking", ("sg", "lsg"))
    _drawn(fig)
    ax = fig.axes[0]
    low, high = ax.get_ylim()
    assert high / low < 10
    shown = _labels_in_view(ax, "y")
    assert len(shown) >= 2 and all(float(text) == pytest.approx(y) for y, text in shown)
    assert not any(t.get_text() for t in ax.yaxis.get_minorticklabels())


def test_legend_names_only_markers_drawn(sweep):
    fig = figures.learning_curves(sweep.curves, sweep.runs, "cartpole")  # no best checkpoints here
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "final policy's evaluation (median)" in labels
    assert "best checkpoint's evaluation (median)" not in labels


def test_parameter_axis_under_a_decade_has_no_crowded_minor_labels(tmp_path):
    rows = synthetic_grid("cartpole", topologies=([8], [8, 8]), updates=2)  # 57 and 129 parameters
    fig = figures.score_vs_params(load(write_ledger(tmp_path, rows)).runs, "cartpole")
    _drawn(fig)
    for ax in fig.axes:
        assert not any(t.get_text() for t in ax.xaxis.get_minorticklabels())
        shown = [text for _, text in _labels_in_view(ax, "x")]
        assert len(shown) >= 2 and all(s.replace(",", "").isdigit() for s in shown), shown


def test_parameter_axis_over_a_fraction_of_a_decade_has_few_readable_labels(tmp_path):
    """PopSAN's [256] and [256, 256] (164 k and 230 k parameters) span 0.15 of a
    decade: matplotlib's log locator then falls back to a linear one every
    10,000, and the labels ran into each other."""
    rows = synthetic_grid("cartpole", topologies=([200, 200], [240, 240]), updates=2)
    fig = figures.score_vs_params(load(write_ledger(tmp_path, rows)).runs, "cartpole")
    assert _layout_problems(fig) == []
    for ax in fig.axes:
        low, high = ax.get_xlim()
        assert high / low < 10 ** 0.3
        shown = [text for _, text in _labels_in_view(ax, "x")]
        assert 2 <= len(shown) <= 5 and all(s.replace(",", "").isdigit() for s in shown), shown


def test_many_architectures_stack_the_panels(tmp_path):
    """Fig. 4 with the paper's 31 architectures side by side was 19 in wide, its
    labels unreadable at a page's width: beyond STACK_ABOVE positions, one panel per row."""
    topologies = [[w] * d for w in (2, 4, 8, 16, 32, 64) for d in (1, 2, 4)][:figures.STACK_ABOVE // 2 + 1]
    fig = figures.score_vs_architecture(load(write_ledger(tmp_path, synthetic_grid(
        "cartpole", topologies=topologies, updates=2))).runs, "cartpole")
    ann, snn = fig.axes[:2]
    assert (ann.get_title(), snn.get_title()) == ("ANN", "SNN")
    assert ann.get_position().y0 > snn.get_position().y1  # ANN above SNN
    assert fig.get_figwidth() == max(6.0, 0.3 * len(topologies))  # side by side: twice that
    assert _layout_problems(fig) == []


def test_four_tracking_arms_read_at_a_page_width(tmp_path):
    """tracking_arms' four arms on two topologies: the architecture panels'
    titles ran into each other, and four wide panels in a row (22 in) shrank
    every label to half size in the report; they wrap into 2 x 2."""
    arms = ("sg", "sg_wide", "lsg_fixed", "lsg")
    s = load(write_ledger(tmp_path, synthetic_grid("tracking", nets=arms, topologies=([32], [32, 32]),
                                                   updates=3)))
    fig = figures.score_vs_architecture(s.runs, "tracking")
    assert [ax.get_title() for ax in fig.axes] == [figures.net_title(n) for n in arms]
    assert _layout_problems(fig) == []
    for fig in (figures.tracking_loss_vs_params(s.runs, "tracking", arms, zero_loss=3.7),
                figures.learning_curves(s.curves, s.runs, "tracking", zero_loss=3.7)):
        assert [ax.get_title().split(":")[0] for ax in fig.axes] == [figures.net_title(n) for n in arms]
        assert [ax.get_subplotspec().get_geometry()[:2] for ax in fig.axes] == [(2, 2)] * 4
        assert [bool(ax.get_ylabel()) for ax in fig.axes] == [True, False, True, False]
        assert fig.get_size_inches()[0] <= 11
        assert _layout_problems(fig) == []
