"""Figure text the plot font can draw: a character it has no glyph for (a CJK study name in DejaVu Sans)
is drawn as '?' instead, so matplotlib neither warns on the terminal nor draws empty boxes.

Names keep every character in files, folders, CSV and the HTML report; only figures are affected.
"""

from __future__ import annotations

from functools import lru_cache

from matplotlib import font_manager, ft2font
from matplotlib.axis import Axis
from matplotlib.text import Text

MISSING = "?"


@lru_cache(maxsize=None)
def _charmap(font_path: str) -> frozenset[int]:
    return frozenset(ft2font.FT2Font(font_path).get_charmap())


def drawable(text: str, properties: font_manager.FontProperties | None = None) -> str:
    """``text`` with every character the font of ``properties`` (default: matplotlib's) lacks replaced by '?'."""
    if text.isascii():
        return text
    chars = _charmap(font_manager.findfont(properties or font_manager.FontProperties(), fallback_to_default=True))
    return "".join(c if c.isspace() or ord(c) in chars else MISSING for c in text)


def _texts(artist):
    """The Text artists in ``artist`` and its children but the tick labels: an axis's numbers, which matplotlib
    formats itself (digits, its minus sign), are not searched (asking an axis for them makes its ticks)."""
    if isinstance(artist, Text):
        yield artist
    if isinstance(artist, Axis):
        yield artist.label
        return
    for child in artist.get_children():
        yield from _texts(child)


def make_drawable(fig) -> None:
    """Replace, in every text of ``fig`` (titles, labels, legends), the characters its font cannot draw.

    Mathtext (``$...$``) is left as it is: its own fonts draw it.
    """
    for artist in _texts(fig):
        text = artist.get_text()
        if not text or text.isascii() or "$" in text:
            continue
        fixed = drawable(text, artist.get_fontproperties())
        if fixed != text:
            artist.set_text(fixed)
