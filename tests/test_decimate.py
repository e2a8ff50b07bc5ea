"""fbl_cli.output.decimate: min/max per pixel column against a per-column loop over the samples, and the
drawn picture of a decimated line against the full one."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

from fbl_cli.output.decimate import decimate_minmax, minmax_indices, pixel_columns


def _columns_of(t: np.ndarray, columns: int) -> np.ndarray:
    """The column of each sample, by the definition (equal widths of the time range), one sample at a time."""
    out = []
    for v in t:
        k = int((v - t[0]) / (t[-1] - t[0]) * columns)
        out.append(min(k, columns - 1))
    return np.array(out)


def _series(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A ringing torque-like signal with spikes, on an uneven time base."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5e-3, 1.0e-3, n))
    y = np.sin(40 * t) * np.exp(-t) + 0.05 * rng.standard_normal(n)
    y[rng.integers(0, n, 7)] += rng.choice([-3.0, 3.0], 7)  # isolated peaks, one sample wide
    return t, y


@pytest.mark.parametrize("n, columns, seed", [(2900, 1300, 0), (2900, 100, 1), (50_000, 777, 2), (10, 3, 3)])
def test_every_column_keeps_its_lowest_and_highest_sample(n, columns, seed):
    t, y = _series(n, seed)
    td, yd = decimate_minmax(t, y, columns)
    keep = minmax_indices(t, y, columns)
    assert len(td) <= 2 * columns + 2
    assert np.all(np.diff(td) > 0)  # time order, no sample twice
    np.testing.assert_array_equal(td, t[keep])  # samples of the series, at their own times
    np.testing.assert_array_equal(yd, y[keep])
    assert yd.max() == y.max() and yd.min() == y.min()
    assert td[0] == t[0] and td[-1] == t[-1]
    col, col_d = _columns_of(t, columns), _columns_of(td, columns)
    for k in np.unique(col):
        assert yd[col_d == k].max() == y[col == k].max()
        assert yd[col_d == k].min() == y[col == k].min()


def test_short_series_and_nan_samples():
    t = np.linspace(0.0, 1.0, 7)
    np.testing.assert_array_equal(minmax_indices(t, np.sin(t), 3), np.arange(7))  # 7 <= 2 x 3 + 2: all
    t = np.linspace(0.0, 1.0, 1000)
    y = np.cos(9 * t)
    y[::3] = np.nan  # a nan is never a column's extreme while the column has numbers
    _, yd = decimate_minmax(t, y, 50)
    assert np.isfinite(yd[1:-1]).all()
    assert np.nanmax(yd) == np.nanmax(y) and np.nanmin(yd) == np.nanmin(y)


def _picture(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    fig = plt.figure(figsize=(4, 2), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.plot(t, y, color="k", lw=1, antialiased=False)
    ax.set_xlim(t[0], t[-1])
    ax.set_ylim(-4, 4)
    ax.axis("off")
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., 0] < 128
    plt.close(fig)
    return image


def test_the_decimated_line_draws_the_full_lines_picture():
    t, y = _series(20_000, 4)
    fig = plt.figure(figsize=(4, 2))
    columns = pixel_columns(fig, dpi=100)
    plt.close(fig)
    assert columns == 400
    full, thin = _picture(t, y), _picture(*decimate_minmax(t, y, columns))
    # every pixel column's span (highest and lowest row drawn) is drawn in the other picture too, in the same
    # column or the next (the line to a one-sample spike may lean across one column), a pixel of rounding apart
    rows = np.arange(full.shape[0])[:, None]
    for image in (full, thin):
        assert image.any(axis=0).all()
    top = lambda im: np.where(im, rows, im.shape[0]).min(0)
    bottom = lambda im: np.where(im, rows, -1).max(0)
    near = lambda v, f: np.array([f(v[max(0, c - 1):c + 2]) for c in range(len(v))])
    for a, b in ((full, thin), (thin, full)):
        assert np.all(top(a) >= near(top(b), np.min) - 1)
        assert np.all(bottom(a) <= near(bottom(b), np.max) + 1)
    assert abs(int(top(full).min()) - int(top(thin).min())) <= 1  # the highest peak at the same height
    assert abs(int(bottom(full).max()) - int(bottom(thin).max())) <= 1
