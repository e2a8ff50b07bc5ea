"""output.loop_plots: the figure names an unstable loop and says its margins are not defined, as the CSV does."""

import math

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
