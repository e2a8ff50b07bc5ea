"""output.loop_plots: the figure names an unstable loop and says its margins are not defined, as the CSV does."""

import math
from itertools import pairwise

import numpy as np

from fbl_cli.control import loop_analysis as la
from fbl_cli.control import lti
from fbl_cli.output.loop_plots import plot_loop_margins


def test_an_unstable_pose_is_named_with_its_margin_note_and_a_stable_one_with_its_margins():
    import matplotlib.pyplot as plt

    # P(s) = 1/(s - 5) sampled at 1 ms under u = -k y: k = 3 leaves the pole at z = e^(5 Ts) - 3 (e^(5 Ts) - 1)/5 > 1
    plant = la.sampled_plant([[5.0]], [[1.0]], [[1.0]], 1e-3)
    unstable = la.analyse(plant, lti.static([[-3.0]]), np.array([1.0]), "toy", "home")
    stable = la.analyse(plant, lti.static([[-50.0]]), np.array([1.0]), "toy", "target")
    assert math.exp(5e-3) - 3 * (math.exp(5e-3) - 1) / 5 > 1 and not unstable.stable and stable.stable
    fig = plot_loop_margins(la.LoopAnalysis(True, "", [unstable, stable]))
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    plt.close(fig)
    assert labels[0] == "home: UNSTABLE, margins\nnot defined: closed loop unstable (1 RHP pole)"
    assert labels[1] == f"target: DM {1e3 * stable.delay_margin:.2g} ms, Ms {stable.peak_sensitivity:.2g}"


def test_the_fixed_layout_keeps_every_label_inside_the_figure():
    """The panels are placed in inches, not measured: for 1, 3 and 5 controllers each panel with its tick labels,
    axis labels, title and legend (matplotlib's own tight box of it, what a tight bounding box would measure) lies
    inside the canvas and clear of the panels beside it, and so does the wrapped figure title."""
    import matplotlib.pyplot as plt

    plant = la.sampled_plant([[5.0]], [[1.0]], [[1.0]], 1e-3)
    for n in (1, 3, 5):
        margins = [la.analyse(plant, lti.static([[-k]]), np.array([1.0]), f"controller_{c}", pose)
                   for c in range(n) for pose, k in (("home", 3.0), ("target 1", 50.0))]
        fig = plot_loop_margins(la.LoopAnalysis(True, "", margins))
        fig.canvas.draw()
        renderer, canvas = fig.canvas.get_renderer(), fig.bbox
        boxes = [[ax.get_tightbbox(renderer) for ax in fig.axes[c::n]] for c in range(n)]  # columns (rows first)
        for box in [b for column in boxes for b in column] + [fig._suptitle.get_window_extent(renderer)]:
            assert (box.x0 >= canvas.x0 and box.x1 <= canvas.x1 and box.y0 >= canvas.y0
                    and box.y1 <= canvas.y1), (n, box, canvas)
        for left, right in pairwise(boxes):  # side by side: clear of each other, row by row
            assert all(a.x1 < b.x0 for a, b in zip(left, right)), n
        for column in boxes:  # one above the other
            assert all(a.y0 > b.y1 for a, b in pairwise(column)), n
        assert fig._suptitle.get_window_extent(renderer).y0 > max(b.y1 for b in boxes[0])
        plt.close(fig)
