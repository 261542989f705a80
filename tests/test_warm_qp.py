"""WarmQP: the lean calls give OSQP's public API's solutions, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from toolbox.warm_qp import WarmQP

SETTINGS = {
    "verbose": False,
    "polishing": True,
    "warm_starting": True,
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "adaptive_rho_interval": 25,
}


def _problem(public: bool) -> WarmQP:
    # min |z|² + q·z subject to the box |z| <= 1 and four rows g·z >= b (dense pattern).
    p = sp.csc_matrix(2.0 * np.eye(2))
    a = sp.csc_matrix(np.vstack([np.eye(2), np.ones((4, 2))]))
    lo = np.concatenate([[-1.0, -1.0], np.full(4, -np.inf)])
    hi = np.concatenate([[1.0, 1.0], np.full(4, np.inf)])
    return WarmQP(sp.triu(p, format="csc"), np.zeros(2), a, lo, hi, public=public, **SETTINGS)


def test_the_lean_path_is_taken_with_this_osqp() -> None:
    assert _problem(public=False).lean
    assert not _problem(public=True).lean


def test_lean_and_public_calls_agree_bit_for_bit_over_a_run_of_updates() -> None:
    rng = np.random.default_rng(3)
    lean, public = _problem(False), _problem(True)
    for _ in range(60):
        q = rng.normal(size=2) * 3
        g = rng.normal(size=(4, 2))
        b = rng.uniform(-1.5, 0.2, size=4)
        ax = np.concatenate([[1.0], g[:, 0], [1.0], g[:, 1]])  # CSC order: column by column
        lo = np.concatenate([[-1.0, -1.0], b])
        start = rng.uniform(-1, 1, size=2) if rng.uniform() < 0.5 else None
        answers = []
        for qp in (lean, public):
            qp.update(q=q, l=lo, Ax=ax)
            if start is not None:
                qp.warm_start(start)
            answers.append(qp.solve())
        (s1, x1, i1), (s2, x2, i2) = answers
        assert s1 == s2
        assert i1 == i2
        np.testing.assert_array_equal(x1, x2)


def test_a_box_qp_has_the_clipped_minimiser() -> None:
    # Without binding rows the minimiser of |z|² + q·z in the box is clip(-q/2, -1, 1).
    qp = _problem(False)
    for q in ([-3.0, 0.5], [0.4, 5.0], [-1.0, -1.0]):
        qp.update(q=np.array(q))
        solved, z, _ = qp.solve()
        assert solved
        np.testing.assert_allclose(z, np.clip(-np.array(q) / 2, -1, 1), atol=1e-6)


@pytest.mark.parametrize("public", [False, True])
def test_an_infeasible_problem_is_not_solved(public: bool) -> None:
    qp = _problem(public)
    # z_v + z_ω >= 3 cannot hold in the unit box.
    qp.update(l=np.concatenate([[-1.0, -1.0], [3.0, -np.inf, -np.inf, -np.inf]]))
    solved, _, iterations = qp.solve()
    assert not solved
    assert iterations > 0


def test_a_wrong_size_is_refused() -> None:
    with pytest.raises(ValueError, match="update_data_mat"):
        _problem(False).update(Ax=np.ones(3))
