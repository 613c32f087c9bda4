"""Constraint specification and resolution (Eq. 21-25, text after Eq. 30)."""

import numpy as np
import pytest

from msopt import AeroData, Constraints, TermSpec

K = np.array([0.0, 0.1, 0.5, 1.0, 2.0])


def data(k=K, **kw):
    return AeroData(k, np.ones((k.size, 3, 4), complex), b=1.0, n_s=2, n_c=1, n_g=1, **kw)


def test_global_defaults_and_gust_a2():
    t = Constraints(kf=1.0, kg=2.0).resolve(data())
    assert t.k0.all()
    assert t.a2_zero[:, 3].all() and not t.a2_zero[:, :3].any()
    # A2 = 0 replaces the inherited k_f match on the gust column (paper, after Eq. 30)
    assert (t.kf_index[:, :3] == 3).all() and (t.kf_index[:, 3] == -1).all()
    assert (t.kg_index == 4).all()
    assert "A2=0" in t.describe()


def test_column_then_term_overrides():
    c = Constraints(
        kf=1.0, kg=1.0,
        columns={0: TermSpec(kg=0.1, kf=None)},
        terms={(1, 0): TermSpec(kg=2.0, a2_zero=True), (2, 2): TermSpec(k0=False)},
    )
    t = c.resolve(data())
    assert t.kg_index[0, 0] == 1 and t.kf_index[0, 0] == -1
    assert t.kg_index[1, 0] == 4 and t.a2_zero[1, 0]
    assert not t.k0[2, 2] and t.k0[2, 1]
    assert t.rows(1, 0) == [("re", 0), ("a2", -1), ("im", 4)]


@pytest.mark.parametrize(
    "c, match",
    [
        (Constraints(kf=0.7), r"kf = 0.7 is not a tabulated reduced frequency"),
        (Constraints(kg=0.3), r"kg = 0.3 is not a tabulated"),
        (Constraints(columns={7: TermSpec(kf=1.0)}), r"column index 7 outside 0..3"),
        (Constraints(terms={(5, 0): TermSpec(kf=1.0)}), r"term \(5, 0\) outside the 3 x 4 table"),
    ],
)
def test_bad_constraints(c, match):
    with pytest.raises(ValueError, match=match):
        c.resolve(data())


def test_zero_kf_rejected():
    with pytest.raises(ValueError, match=r"kf must be a positive tabulated k, got 0.0"):
        Constraints(kf=0.0)
    with pytest.raises(ValueError, match=r"kg = 0.0 is the k = 0 point"):
        Constraints(columns={0: TermSpec(kg=0.0)}).resolve(data())


def test_k0_needs_a_zero_point_and_near_zero_needs_tolerance():
    kn = np.array([1e-6, 0.1, 0.5, 1.0, 2.0])
    with pytest.raises(ValueError, match=r"no k = 0 point: k\[0\] = 1e-06 > k0_tol = 0.0; "
                                         r".* k0_tol >= 1e-06"):
        Constraints(k0_tol=0.0).resolve(data(kn))
    t = Constraints(k0_tol=1e-5).resolve(data(kn))
    assert t.k0_index == 0
    # the default k0_tol (1e-3) accepts a quasi-steady first point, and says so
    t = Constraints().resolve(data(np.array([1e-3, 0.1, 0.5, 1.0, 2.0])))
    assert t.k0_index == 0 and "k = 0 point: k[0] = 0.001" in t.describe()
    with pytest.raises(ValueError, match=r"k\[0\] = 0.002 > k0_tol = 0.001"):
        Constraints().resolve(data(np.array([2e-3, 0.1, 0.5, 1.0, 2.0])))
    assert Constraints(k0=False).resolve(data(kn)).count() == 3  # only A2 = 0 on the gust column
    with pytest.raises(ValueError, match=r"kf = 1e-06 is the k = 0 point"):
        Constraints(k0_tol=1e-5, kf=1e-6).resolve(data(kn))


def test_bad_spec_types():
    with pytest.raises(TypeError, match=r"columns\[0\] must be a TermSpec"):
        Constraints(columns={0: {"kf": 1.0}})
    with pytest.raises(TypeError, match=r"terms keys must be \(row, column\) pairs"):
        Constraints(terms={3: TermSpec()})
    with pytest.raises(ValueError, match=r"k0_tol must be >= 0"):
        Constraints(k0_tol=-1)
