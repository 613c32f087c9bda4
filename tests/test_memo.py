"""The fits' memory of their warm starts (msopt.fit._memo): a fit that takes over an
earlier fit's ALS warm start and projection gives the same numbers, bit for bit, as the
same fit from scratch, and different inputs never share a stored result."""

import numpy as np
import pytest

from msopt.fit import _memo, fit_nlp


def test_key_tells_inputs_apart():
    a = np.arange(6.0).reshape(2, 3)
    assert _memo.key(a, 1, "x") == _memo.key(a.copy(), 1, "x")
    assert _memo.key(a, 1) != _memo.key(a.T, 1)  # same bytes, other shape
    assert _memo.key(a, 1) != _memo.key(a.astype(np.float32), 1)
    b = a.copy()
    b[1, 2] = np.nextafter(b[1, 2], 10.0)  # one ulp apart
    assert _memo.key(a) != _memo.key(b)
    assert _memo.key((a, None)) != _memo.key((None, a))


def test_recall_computes_once_per_key_and_keeps_the_latest():
    _memo.clear()
    calls = []

    def make(v):
        return lambda: calls.append(v) or v

    assert _memo.recall("s", b"k", make(1)) == 1
    assert _memo.recall("s", b"k", make(2)) == 1  # stored
    assert _memo.recall("t", b"k", make(3)) == 3  # another stage
    for i in range(_memo.SIZE):
        _memo.recall("u", bytes([i]), make(10 + i))
    assert _memo.recall("s", b"k", make(4)) == 4  # the oldest was dropped
    assert calls == [1, 3, *range(10, 10 + _memo.SIZE), 4]
    _memo.clear()


@pytest.fixture(scope="module")
def ha145b():
    import problems

    return problems.load("ha145b")


def test_fit_after_an_earlier_one_is_the_same_fit(ha145b):
    p = ha145b
    kw = dict(lags=4, constraints=p.constraints, free_roots=True)
    _memo.clear()
    alone = fit_nlp(p.aero, **kw)
    again = fit_nlp(p.aero, **kw)  # warm start and projection taken over
    assert again.eps_total == alone.eps_total
    for name in ("A0", "A1", "A2", "D", "E", "R"):
        np.testing.assert_array_equal(again[name], alone[name])
    # other weights: another problem, fitted afresh (its eps_t differs)
    W = np.ones_like(np.abs(p.aero.Q))
    other = fit_nlp(p.aero, **kw, weighting=W)
    _memo.clear()
    assert fit_nlp(p.aero, **kw, weighting=W).eps_total == other.eps_total
    assert other.eps_total != alone.eps_total
    _memo.clear()
