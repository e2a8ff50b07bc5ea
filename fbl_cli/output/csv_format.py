"""Numbers as CSV text, compiled: the bytes Python's ``'%.10g' % x`` gives, row by row, ~10x faster.

A sweep writes each configuration's time series (thousands of rows of ~50-100 columns) as CSV at 10
significant digits; Python's formatting of a float (~0.3 us each) was most of the time a configuration
spends writing. Here each value's ten digits are had in floating point: the value is scaled to
[1e9, 1e10) and rounded, which is exact unless the scaled value lies within ``TIE_BAND`` of a half
(the scaling's round-off could then decide the rounding). Those values (about one in 10^5), and
zeros' signs aside every value that is not a finite normal number of moderate size, are formatted by
Python itself and copied in: the text is Python's, byte for byte.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency; without it Python formats every value
    njit = None

PRECISION = 10  # significant digits: '%.10g'
FORMAT = f"%.{PRECISION}g"
TIE_BAND = 1e-5
"""How close to a half (in units of the last digit) a scaled value may come before Python decides: the
scaling's error is below 4 ulp of a number under 1e10, 8e-6."""
POWERS = np.array([10.0 ** k for k in range(300)])  # 10^k, k < 300: as Python's pow gives them
WIDEST = 18  # characters of the longest value: '-1.234567891e-100' and its separator


def _digits(x: float) -> tuple[bool, int, int]:
    """(sure, D, X): ``abs(x)`` = D 10^(X - 9) rounded to ten digits, D in [1e9, 1e10); not sure: ask Python."""
    ax = abs(x)
    if not (1e-290 < ax < 1e290):  # zero, subnormal, huge, inf, nan
        return False, 0, 0
    e = math.floor(math.log10(ax))
    scaled = 0.0
    for _ in range(3):  # log10 may be one off near a power of ten
        k = PRECISION - 1 - e
        scaled = ax * POWERS[k] if k >= 0 else ax / POWERS[-k]
        if scaled < 1e9:
            e -= 1
        elif scaled >= 1e10:
            e += 1
        else:
            break
    if not 1e9 <= scaled < 1e10:
        return False, 0, 0
    whole = math.floor(scaled)
    if abs(scaled - whole - 0.5) < TIE_BAND:
        return False, 0, 0
    d = int(whole) + (1 if scaled - whole > 0.5 else 0)
    if d == 10 ** PRECISION:  # 9999999999.7 rounds up a decade
        d, e = 10 ** (PRECISION - 1), e + 1
    return True, d, e


def _classify(values: np.ndarray, sure: np.ndarray, digits: np.ndarray, exponents: np.ndarray) -> None:
    """Each value's digits and exponent (``_digits``), or not sure; a zero is sure (its sign read here)."""
    rows, cols = values.shape
    for i in range(rows):
        for j in range(cols):
            x = values[i, j]
            if x == 0.0:
                sure[i, j], digits[i, j], exponents[i, j] = True, 0, 0
            else:
                sure[i, j], digits[i, j], exponents[i, j] = _digits(x)


def _put_value(out: np.ndarray, n: int, x: float, d: int, e: int, digit: np.ndarray) -> int:
    """Write one sure value as '%.10g' does: fixed for -4 <= e < 10, else d.ddde+XX; trailing zeros gone.
    ``digit``: room for the ten digits."""
    if x < 0.0 or (x == 0.0 and math.copysign(1.0, x) < 0.0):
        out[n] = 45  # '-'
        n += 1
    if x == 0.0:
        out[n] = 48
        return n + 1
    u, ten = np.uint64(d), np.uint64(10)  # unsigned: a division by 10 is a multiplication, no sign fix-up
    for k in range(PRECISION - 1, -1, -1):
        q = u // ten
        digit[k] = np.uint8(48 + (u - q * ten))
        u = q
    last = PRECISION - 1
    while last > 0 and digit[last] == 48:
        last -= 1  # the last non-zero digit
    if -4 <= e < PRECISION:
        if e >= 0:
            for k in range(e + 1):
                out[n + k] = digit[k]
            n += e + 1
            if last > e:
                out[n] = 46  # '.'
                n += 1
                for k in range(e + 1, last + 1):
                    out[n] = digit[k]
                    n += 1
        else:
            out[n], out[n + 1] = 48, 46  # '0.'
            n += 2
            for _ in range(-e - 1):
                out[n] = 48
                n += 1
            for k in range(last + 1):
                out[n + k] = digit[k]
            n += last + 1
        return n
    out[n] = digit[0]
    n += 1
    if last > 0:
        out[n] = 46
        n += 1
        for k in range(1, last + 1):
            out[n] = digit[k]
            n += 1
    out[n], out[n + 1] = 101, 45 if e < 0 else 43  # 'e-' or 'e+'
    n += 2
    a = abs(e)
    if a >= 100:
        out[n] = 48 + a // 100
        n += 1
    out[n], out[n + 1] = 48 + (a // 10) % 10, 48 + a % 10
    return n + 2


def _write(values: np.ndarray, sure: np.ndarray, digits: np.ndarray, exponents: np.ndarray, spelled: np.ndarray,
           starts: np.ndarray, out: np.ndarray) -> int:
    """The rows as CSV into ``out`` (',' between values, '\\n' after each row); the values not sure are copied
    from ``spelled`` (the k-th of them at ``starts[k]:starts[k + 1]``). Returns the length written."""
    rows, cols = values.shape
    n, k = 0, 0
    digit = np.empty(PRECISION, dtype=np.uint8)
    for i in range(rows):
        for j in range(cols):
            if j:
                out[n] = 44
                n += 1
            if sure[i, j]:
                n = _put_value(out, n, values[i, j], digits[i, j], exponents[i, j], digit)
            else:
                for b in range(starts[k], starts[k + 1]):
                    out[n] = spelled[b]
                    n += 1
                k += 1
        out[n] = 10
        n += 1
    return n


if njit is not None:
    _digits = njit(cache=True, inline="always")(_digits)
    _classify = njit(cache=True)(_classify)
    _put_value = njit(cache=True, inline="always")(_put_value)
    _write = njit(cache=True)(_write)


def numbers_csv(values: np.ndarray) -> bytes:
    """The rows of a 2-D float array as CSV bytes, each value as ``'%.10g' % x``, ',' between, '\\n' after each.

    The same bytes as ``np.savetxt(.., fmt='%.10g', delimiter=',')`` (nan as 'nan', -0.0 as '-0')."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.ndim != 2:
        raise ValueError(f"numbers_csv: a 2-D array is needed; got {values.ndim} dimensions")
    if njit is None or values.size == 0:
        row = ",".join([FORMAT] * values.shape[1]) + "\n"
        return "".join(row % tuple(r) for r in values.tolist()).encode("ascii")
    sure = np.empty(values.shape, dtype=np.bool_)
    digits = np.empty(values.shape, dtype=np.int64)
    exponents = np.empty(values.shape, dtype=np.int64)
    _classify(values, sure, digits, exponents)
    asked = [(FORMAT % x).encode("ascii") for x in values[~sure].tolist()]  # row by row, as _write meets them
    spelled = np.frombuffer(bytearray(b"".join(asked)), dtype=np.uint8)  # writable: one compiled type
    starts = np.zeros(len(asked) + 1, dtype=np.int64)
    np.cumsum([len(a) for a in asked], out=starts[1:])
    out = np.empty(values.size * WIDEST + values.shape[0] + len(spelled), dtype=np.uint8)
    n = _write(values, sure, digits, exponents, spelled, starts, out)
    return out[:n].tobytes()


def header_csv(columns: Sequence[str]) -> bytes:
    """One CSV row of column names (quoted where they need it), '\\n' after."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([str(c) for c in columns])
    return buf.getvalue().encode("utf-8")
