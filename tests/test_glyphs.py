"""Figure text the plot font can draw (output/glyphs.py): the texts searched are every text of the figure but its
axes' tick labels (checked against matplotlib's own findobj), and a character the font lacks becomes '?'."""

import matplotlib.pyplot as plt
from matplotlib.text import Text

from fbl_cli.output.glyphs import MISSING, _texts, make_drawable


def test_every_text_but_the_tick_labels_is_searched_and_made_drawable():
    fig, axes = plt.subplots(2, 1, layout="constrained")
    twin = axes[0].twinx()
    axes[0].plot([0, 1], [0, 2e-5], label="研究 µm ±")
    twin.plot([0, 1], [1, 0], label="twin 研")
    axes[0].set_title("title 研究")
    axes[1].set_xlabel("x 研")
    twin.set_ylabel("y 研")
    axes[0].legend()
    axes[1].text(0.5, 0.5, "note 研")
    fig.suptitle("suptitle 研")
    fig.legend(handles=axes[0].get_legend_handles_labels()[0], loc="outside lower center")
    ticks = {id(t) for ax in (*axes, twin) for axis in (ax.xaxis, ax.yaxis)
             for t in (*[x for tick in axis.get_major_ticks() + axis.get_minor_ticks() for x in (tick.label1, tick.label2)],
                       axis.get_offset_text())}
    expected = {id(t) for t in fig.findobj(Text)} - ticks
    assert {id(t) for t in _texts(fig)} == expected
    make_drawable(fig)
    shown = [t.get_text() for t in fig.findobj(Text) if id(t) not in ticks and t.get_text()]
    assert "title ??" in shown and "suptitle ?" in shown and "x ?" in shown and "y ?" in shown
    assert "note ?" in shown and shown.count("?? µm ±") == 2  # the axes' legend and the figure's
    assert not any("研" in t for t in shown) and MISSING == "?"
    plt.close(fig)
