"""matplotlib's JavaScript animation player made to work offline (no stylesheet from a CDN)."""

from __future__ import annotations

import re

# matplotlib's player draws its buttons with Font Awesome, a stylesheet from a CDN: offline they are blank.
# The same glyphs as text instead, so a page works without a network.
NETWORK_LINK = re.compile(r"""<link\b[^>]*\bhref\s*=\s*["']?\s*(?:https?:)?//[^>]*>""", re.I)
ICONS = {"play": "\u25b6", "pause": "\u275a\u275a", "step-forward": "\u25b6|", "step-backward": "|\u25c0",
         "fast-forward": "\u25b6\u25b6|", "fast-backward": "|\u25c0\u25c0", "plus": "+", "minus": "\u2212"}
ICON_STYLE = ("<style>i.fa{font-style:normal}" + "".join(f'.fa-{k}::before{{content:"{v}"}}' for k, v in ICONS.items())
              + ".fa-flip-horizontal{display:inline-block;transform:scaleX(-1)}</style>")


def offline(player: str) -> str:
    """matplotlib's player without its network stylesheet, its icons drawn as text (idempotent)."""
    player = NETWORK_LINK.sub("", player)
    return player if ICON_STYLE in player else ICON_STYLE + player
