"""Time series thinned for drawing to what a figure's pixels can show, peaks kept (min/max per pixel column).

A line of thousands of samples across a thousand pixel columns draws, in each column, the vertical span from
its lowest to its highest sample; the samples in between add nothing to the picture. Keeping, per column,
the sample of the lowest and of the highest value (in time order), and the first and last sample, draws the
same picture from at most 2 x columns + 2 points: every peak, at its own time and value.
"""

from __future__ import annotations

import numpy as np

from fbl_cli.output.files import FIGURE_DPI


def pixel_columns(fig, dpi: float = FIGURE_DPI) -> int:
    """The pixel columns across ``fig`` as written at ``dpi``: no axes in it is wider."""
    return max(1, int(np.ceil(fig.get_figwidth() * dpi)))


def minmax_indices(t: np.ndarray, y: np.ndarray, columns: int) -> np.ndarray:
    """Indices (ascending) of the samples kept by ``decimate_minmax``: per column of the time range split
    into ``columns`` equal widths, its lowest and highest sample, and the first and last sample overall.

    ``t`` ascending; a nan counts as neither low nor high unless a column holds nothing else. All indices
    if there are no more than 2 x columns + 2 samples.
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    n = len(t)
    if n <= 2 * columns + 2:
        return np.arange(n)
    span = t[-1] - t[0]
    if not span > 0:
        bins = np.zeros(n, int)
    else:
        bins = np.minimum(((t - t[0]) * (columns / span)).astype(int), columns - 1)
    finite = np.isfinite(y)
    low = np.where(finite, y, np.inf)  # a nan never the column's lowest or highest when it has a number
    high = np.where(finite, y, -np.inf)
    starts = np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])
    by_low = np.lexsort((low, bins))  # per column (bins ascending, as t), the lowest first
    by_high = np.lexsort((-high, bins))  # per column, the highest first
    keep = np.concatenate([[0, n - 1], by_low[starts], by_high[starts]])
    return np.unique(keep)


def decimate_minmax(t: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` thinned to at most 2 x ``columns`` + 2 samples that draw the same line ``columns`` pixels wide.

    Parameters
    ----------
    t : array, ascending
        Sample times (any unit).
    y : array
        Values at ``t``.
    columns : int
        Pixel columns the time range is drawn across (``pixel_columns`` of the figure bounds it).

    Returns
    -------
    tuple of arrays
        The kept samples, in time order: per column its lowest and highest sample, and the first and last.
        Every value kept is a sample of ``y`` at its own time; the global minimum and maximum are kept.
    """
    keep = minmax_indices(t, y, columns)
    return np.asarray(t)[keep], np.asarray(y)[keep]
