"""output.csv_format: the compiled '%.10g' CSV formatter gives Python's bytes, value for value."""

from __future__ import annotations

import io

import numpy as np
import pytest

from fbl_cli.output import csv_format
from fbl_cli.output.csv_format import header_csv, numbers_csv


def _python(values: np.ndarray) -> bytes:
    """The reference: numpy's savetxt, i.e. Python's own '%.10g' of each value."""
    buf = io.StringIO()
    np.savetxt(buf, values, fmt="%.10g", delimiter=",")
    return buf.getvalue().encode("ascii")


def _neighbours(x: float, count: int = 3) -> list[float]:
    out, lo, hi = [x], x, x
    for _ in range(count):
        lo, hi = np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)
        out += [lo, hi]
    return out


def test_random_values_of_every_magnitude_and_sign():
    rng = np.random.default_rng(15)
    mantissa = rng.uniform(1.0, 10.0, 60_000) * rng.choice([-1.0, 1.0], 60_000)
    values = (mantissa * 10.0 ** rng.integers(-320, 308, 60_000)).reshape(-1, 40)
    assert numbers_csv(values) == _python(values)
    series = rng.standard_normal((2_000, 47)) * np.logspace(-12, 3, 47)  # a time series' spread of columns
    assert numbers_csv(series) == _python(series)


def test_ties_decades_and_special_values():
    """Halves at the tenth digit (exact and a few ulp off), the roundings that carry into a new decade, the
    edges of fixed and exponent notation, zeros of both signs, nan, inf, subnormals, short decimals."""
    special = [0.0, -0.0, np.nan, -np.nan, np.inf, -np.inf, 5e-324, -2.2e-308, 1e-290, 1e290, 1.7976931348623157e308,
               0.5, 2.5, -1.5, 1.0, 0.1, 0.2, 0.3, 1e-4, 1e-5, 123456.0, 1e16, 1e9, 1e10, 3.0, 100.0]
    edges = []
    for e in range(-12, 14):
        edges += _neighbours(10.0 ** e)
        edges += _neighbours(9.9999999995 * 10.0 ** e)  # rounds up a decade, or not
        edges += _neighbours(1.0000000005 * 10.0 ** e)  # a half at the tenth digit
        edges += _neighbours(1.2345678905 * 10.0 ** e)
        edges += _neighbours(9.999999999 * 10.0 ** e)
    for k in range(1, 2000):  # exactly representable halves: k + 0.5 with ten digits before them
        edges.append(1_000_000_000 + k + 0.5)
        edges.append(-(4_000_000_000 + 2 * k + 0.5))
    values = np.array(special + edges + [0.0] * (-len(special + edges) % 10)).reshape(-1, 10)
    assert numbers_csv(values) == _python(values)


def test_compiled_path_is_the_one_taken(monkeypatch):
    """Most values never reach Python's formatting (those of a time series: none at all)."""
    pytest.importorskip("numba")
    asked = []
    real = csv_format.FORMAT

    class Counting(str):
        def __mod__(self, x):
            asked.append(x)
            return real % x

    monkeypatch.setattr(csv_format, "FORMAT", Counting(real))
    values = np.random.default_rng(3).standard_normal((500, 20))
    assert numbers_csv(values) == _python(values)
    assert len(asked) <= 2


def test_header_quotes_names_as_csv_does_and_shapes_are_checked():
    assert header_csv(["time [s]", "a,b", 'say "hi"']) == b'time [s],"a,b","say ""hi"""\n'
    assert numbers_csv(np.zeros((0, 3))) == b""
    with pytest.raises(ValueError, match="2-D"):
        numbers_csv(np.zeros(3))
