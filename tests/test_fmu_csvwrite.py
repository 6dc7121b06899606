"""dmeda_ctrl.fmu.csvwrite: the exact CSV formatter, its arithmetic proved for every exponent of a double."""

from __future__ import annotations

from collections.abc import Iterator
from fractions import Fraction

import numpy as np
import pytest

from dmeda_ctrl.fmu import csvwrite


@pytest.fixture(params=["compiled", "python"])
def formatter(request, monkeypatch):
    """Both formatters: the compiled one (required here) and the Python fallback."""
    if request.param == "python":
        monkeypatch.setattr(csvwrite, "_library", lambda: "switched off in the test")
    elif csvwrite.formatter_status() != "compiled":
        pytest.fail(f"the compiled CSV formatter is unavailable: {csvwrite.formatter_status()}")
    return request.param


# --- the compiled formatter's arithmetic (c/csvfmt.c), proved for every exponent of a double ---

_Q_RANGE = range(-1074, 972)  # v = c 2**q, c < 2**53


def _floor_log10(x: Fraction) -> int:
    k = len(str(x.numerator)) - len(str(x.denominator))
    while Fraction(10) ** k > x:
        k -= 1
    while Fraction(10) ** (k + 1) <= x:
        k += 1
    return k


def _floor_log2(x: Fraction) -> int:
    b = x.numerator.bit_length() - x.denominator.bit_length()
    while Fraction(2) ** b > x:
        b -= 1
    while Fraction(2) ** (b + 1) <= x:
        b += 1
    return b


def _k(q: int, wide: bool) -> int:
    """csvfmt.c's decimal exponent: floor(log10 2**q), or floor(log10 (3/4) 2**q) at a power of two."""
    return (q * 78913) >> 18 if wide else (q * 157827 - 65536) >> 19


def test_the_power_table_is_ten_to_minus_k_rounded_up_to_128_bits():
    table = csvwrite.power_table()
    lo, hi = csvwrite.K_RANGE
    assert len(table) == hi - lo + 1 == 619
    for k, g in zip(range(lo, hi + 1), table):
        exact = Fraction(10) ** -k * Fraction(2) ** (127 - _floor_log2(Fraction(10) ** -k))
        assert 2**127 <= g < 2**128 and 0 <= g - exact < 1, k


def test_the_integer_logarithms_hold_for_every_exponent():
    """k, b = floor(log2 10**-k) and the shift h as csvfmt.c computes them, against exact ones."""
    lo, hi = csvwrite.K_RANGE
    for q in _Q_RANGE:
        for wide in (True, False):
            k = _k(q, wide)
            assert k == _floor_log10(Fraction(2) ** q * (1 if wide else Fraction(3, 4))), (q, wide)
            assert lo <= k <= hi
            b = (-k * 1741647) >> 19
            assert b == _floor_log2(Fraction(10) ** -k), (q, k)
            assert 1 <= q + b + 1 <= 4  # h: the scaled ends (< 2**55) shifted by h stay below 2**59


def _convergent_denominators(alpha: Fraction, x_max: int) -> Iterator[int]:
    """The denominators (at most x_max) of alpha's continued-fraction convergents, in order."""
    n, d, q0, q1 = alpha.numerator, alpha.denominator, 1, 0
    while d:
        a = n // d
        n, d = d, n - a * d
        q0, q1 = q1, a * q1 + q0
        if q1 > x_max:
            return
        yield q1


def _nearest_integer_distance(alpha: Fraction, x_max: int) -> Fraction:
    """min over 1 <= x <= x_max of |x alpha - round(x alpha)| where it is not 0.

    The closest approach is at the last convergent denominator of alpha not above x_max (best
    approximations of the second kind); a denominator of alpha within reach leaves multiples of it.
    """
    num, den = alpha.numerator, alpha.denominator
    if den <= x_max:
        return Fraction(1, den)
    last = max(_convergent_denominators(alpha, x_max), default=1)  # they increase
    r = last * num % den
    return Fraction(min(r, den - r), den)


def test_the_scaled_interval_ends_are_never_within_2_to_the_minus_67_of_an_integer():
    """Why csvfmt.c's comparisons are exact for every double.

    It scales x in {4c - 2, 4c - 1, 4c, 4c + 2} (x < 2**56) by 2**q 10**-k with a g rounded up by
    under one unit, which adds less than 2**-69 (x << h < 2**59, over 2**128); it takes a fraction
    of at least 2**-68 for "not an integer".  That is exact when a non-integer x 2**q 10**-k is
    more than 2**-68 from every integer, for every x below 2**56 and every exponent: checked here
    from the continued fractions of 2**q 10**-k (the closest approach is above 2**-67).
    """
    worst = min(
        _nearest_integer_distance(Fraction(2) ** q * Fraction(10) ** -_k(q, wide), 2**56)
        for q in _Q_RANGE
        for wide in (True, False)
    )
    assert worst > Fraction(1, 2**67), float(worst)
    assert worst < Fraction(1, 2**66)  # the bound is tight: no slack to lose to a table change


def _dragonbox_k(e: int) -> int:
    """csvfmt.c's Dragonbox exponent: floor(log10 2**e) - kappa, kappa = 2."""
    return ((e * 315653) >> 20) - 2


def test_the_dragonbox_scaling_holds_for_every_exponent():
    """k in the table, beta = e + floor(log2 10**-k) in 6 .. 9 (so (2c + 1) << beta fits 64 bits),
    and delta, the interval's scaled width 2**e 10**-k, read off g's high word without error."""
    table, (lo, hi) = csvwrite.power_table(), csvwrite.K_RANGE
    for e in _Q_RANGE:
        k = _dragonbox_k(e)
        assert k == _floor_log10(Fraction(2) ** e) - 2 and lo <= k <= hi, e
        b = (-k * 1741647) >> 19
        assert b == _floor_log2(Fraction(10) ** -k), (e, k)
        beta = e + b
        assert 6 <= beta <= 9 and (2**54 - 1) << beta < 2**64, (e, beta)
        delta = Fraction(2) ** e * Fraction(10) ** -k
        assert table[k - lo] >> 64 >> (63 - beta) == delta.numerator // delta.denominator, e


def _near_integer_multiples(alpha: Fraction, x_max: int, eps: Fraction) -> list[int]:
    """Every x <= x_max whose x alpha is not an integer but within eps of one (eps x_max < 1/2).

    Such an x over the nearest integer is within 1/(2 x**2) of alpha, so (Legendre) it is a
    multiple m q of a convergent's denominator q, at a distance m times q's.
    """
    num, den, out = alpha.numerator, alpha.denominator, []
    for q in _convergent_denominators(alpha, x_max):
        r = q * num % den
        dist, m = Fraction(min(r, den - r), den), 1
        while dist and m * q <= x_max and m * dist < eps:
            out.append(m * q)
            m += 1
    return out


def test_no_dragonbox_product_is_within_2_to_the_minus_64_of_an_integer():
    """Why the Dragonbox path's floors and integer tests are exact for every double.

    It scales x = 2c - 1, 2c, 2c + 1 (c < 2**53; 2**52 <= c for a normal v) by 2**(e - 1) 10**-k
    with a g rounded up by under one unit (an error below 2**-65) and keeps 64 fraction bits: exact
    when every such x alpha is an integer or at least 2**-64 from one.  A few x do come closer
    (three exponents near 2**670), all below the normal range, where no double's x falls.
    """
    eps, close = Fraction(1, 2**64), []
    for e in _Q_RANGE:
        alpha = Fraction(2) ** (e - 1) * Fraction(10) ** -_dragonbox_k(e)
        x_min = 1 if e == -1074 else 2**53 - 1  # c = 1 .. 2**53 - 1 at the subnormals' e
        found = _near_integer_multiples(alpha, 2**54, eps)
        assert all(x < x_min for x in found), (e, [x for x in found if x >= x_min])
        close += [(e, x) for x in found]
    assert close and all(668 <= e <= 670 for e, _ in close), close  # the search finds what it should


def test_the_text_is_reprs_for_random_doubles_of_every_exponent(formatter):
    """Random bit patterns, and random 15- to 17-digit decimals: repr's text (the Dragonbox path
    against an independent implementation)."""
    rng = np.random.default_rng(20261224)
    bits = rng.integers(0, 0x7FF0000000000000, size=20000, dtype=np.uint64)
    low = bits & np.uint64(0xFFF0000000000000) | rng.integers(0, 64, size=bits.size, dtype=np.uint64)
    decimals = [
        float(f"{m}e{x}") for m, x in zip(rng.integers(10**14, 10**17, 5000), rng.integers(-330, 295, 5000))
    ]
    v = np.concatenate([bits.view(np.float64), low.view(np.float64), -np.array(decimals)])
    v = v[np.isfinite(v)]
    text = csvwrite.csv_bytes({"v": v}).decode().split("\n")[1:-1]
    assert text == [repr(x) for x in v.tolist()]


def test_the_text_is_reprs_at_the_hard_places(formatter):
    """Powers of two and ten and their neighbours (the interval's lower end moves there), the
    smallest subnormals, the shortest decimals of every exponent, a time grid: repr's text."""
    p2 = np.ldexp(1.0, np.arange(-1074, 1024))
    p10 = np.array([float(f"1e{e}") for e in range(-323, 309)]).view(np.uint64)
    near10 = (p10[:, None] + np.arange(-3, 4, dtype=np.int64).astype(np.uint64)[None, :]).ravel()
    short = [float(f"{m}e{e}") for e in range(-320, 300, 7) for m in (1, 5, 9, 25, 4999, 123456789)]
    v = np.concatenate(
        [p2, np.nextafter(p2, 0), np.nextafter(p2, np.inf), near10.view(np.float64)]
        + [np.arange(1, 2000, dtype=np.uint64).view(np.float64), np.array(short), np.arange(3000) * 1e-3]
    )
    v = v[np.isfinite(v)]
    text = csvwrite.csv_bytes({"v": v}).decode().split("\n")[1:-1]
    assert text == [repr(x) for x in v.tolist()]
