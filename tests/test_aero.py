"""AeroData / Structure / Problem validation: every bad input names the field."""

import numpy as np
import pytest

from msopt import AeroData, Problem, Structure

K = np.array([0.0, 0.1, 0.5, 1.0])


def Q(n_k=4, r=2, c=2):
    return np.ones((n_k, r, c), complex)


def test_defaults_all_structural():
    d = AeroData(K, Q(), b=2.0)
    assert (d.n_s, d.n_c, d.n_g, d.n_h) == (2, 0, 0, 0)
    assert d.row_labels == ("s1", "s2") and d.col_labels == ("s1", "s2")
    assert not d.Q.flags.writeable


def test_partition_with_controls_gusts_and_hinges():
    d = AeroData(K, Q(r=3, c=4), b=1.0, n_s=2, n_c=1, n_g=1)
    assert d.n_h == 1
    assert d.col_labels == ("s1", "s2", "c1", "g1")
    assert list(d.gust_columns) == [3] and list(d.control_columns) == [2]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"k": np.array([0.0, np.nan, 0.5, 1.0])}, r"k has 1 non-finite"),
        ({"k": np.array([0.0, 0.5, 0.1, 1.0])}, r"sorted increasing; k\[1\] = 0.5"),
        ({"k": np.array([0.0, 0.5, 0.5, 1.0])}, r"duplicated value: k\[1\] = k\[2\] = 0.5"),
        ({"k": np.array([-0.1, 0.1, 0.5, 1.0])}, r"non-negative; k\[0\] = -0.1"),
        ({"Q": Q(n_k=3)}, r"Q has 3 frequency slices but k has 4"),
        ({"Q": np.ones((4, 2), complex)}, r"shape \(n_k, n_rows, n_cols\)"),
        ({"b": 0.0}, r"b \(reference semichord\) must be positive, got 0.0"),
        ({"b": -1.0}, r"must be positive, got -1.0"),
        ({"n_c": 1, "n_g": 2}, r"need at least one structural mode"),
        ({"n_s": 1}, r"partition n_s \+ n_c \+ n_g = 1 \+ 0 \+ 0"),
        ({"n_s": 2, "n_h": 1}, r"n_h \(hinge-moment rows\) must be 0 or n_c = 0"),
        ({"row_labels": ("a",)}, r"row_labels has 1 entries"),
    ],
)
def test_bad_input(kwargs, match):
    args = {"k": K, "Q": Q(), "b": 1.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        AeroData(**args)


def test_nan_in_Q_named():
    q = Q()
    q[2, 1, 0] = np.inf
    with pytest.raises(ValueError, match=r"Q has 1 non-finite .*first at index \(2, 1, 0"):
        AeroData(K, q, b=1.0)


def test_k_index_and_missing_point():
    d = AeroData(K, Q(), b=1.0)
    assert d.k_index(0.5) == 2
    with pytest.raises(ValueError, match=r"kf = 0.7 is not a tabulated reduced frequency"):
        d.k_index(0.7, name="kf")


def test_scaled_mode_scales_row_and_column():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(4, 2, 2)) + 1j * rng.normal(size=(4, 2, 2))
    d = AeroData(K, q, b=1.0).scaled_mode(1, 2.0)
    np.testing.assert_allclose(d.Q[:, 1, 1], 4 * q[:, 1, 1])
    np.testing.assert_allclose(d.Q[:, 0, 1], 2 * q[:, 0, 1])
    np.testing.assert_allclose(d.Q[:, 0, 0], q[:, 0, 0])


def test_structure_and_problem_checks():
    s = Structure(M=[1.0, 2.0], K=[3.0, 4.0])
    np.testing.assert_array_equal(s.M, np.diag([1.0, 2.0]))
    np.testing.assert_array_equal(s.B, np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"K must have shape \(2, 2\), got \(3, 3\)"):
        Structure(M=np.eye(2), K=np.eye(3))
    d = AeroData(K, Q(r=3, c=3), b=1.0)
    with pytest.raises(ValueError, match=r"structure has 2 modes but the .* table has n_s = 3"):
        Problem(aero=d, structure=s)
    with pytest.raises(ValueError, match=r"rho must be positive, got -1"):
        Problem(aero=d, rho=-1)
    with pytest.raises(ValueError, match=r"Problem.constraints must be a msopt.Constraints or "
                                         r"None, got dict"):
        Problem(aero=d, constraints={"kf": 1.0})
