"""numpy-alone linear algebra (multibody.dense, the ``compiled=False`` path of `fbl validate`) against scipy's
routines it stands in for and against the equations each solves; the dense constraint Jacobian against
scipy's sparse one, bit for bit."""

import numpy as np
import pytest
import scipy.linalg as la

from fbl_cli import multibody as mb
from fbl_cli.dynamics.trim import ramp_reference
from fbl_cli.mechanism import build
from fbl_cli.mechanism.fe import with_link_model
from fbl_cli.multibody import dense
from fbl_cli.multibody import equations as eq
from fbl_cli.schema.load import load_study
from tests.test_multibody import every_element_model


def test_lu_solver_solves_and_refuses_a_singular_matrix():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((40, 40))
    b = rng.standard_normal(40)
    x = dense.lu_solver(A)(b)
    assert np.max(np.abs(A @ x - b)) < 1e-12 * np.max(np.abs(A)) * np.max(np.abs(x)) * 40
    assert np.allclose(x, la.lu_solve(la.lu_factor(A), b), rtol=1e-10, atol=1e-12)
    A[:, 7] = 0.0  # an exactly zero pivot: scipy's lu_factor warns, the trim takes it as singular
    assert dense.lu_solver(A) is None
    A[:, 7] = np.nan
    assert dense.lu_solver(A) is None


@pytest.mark.parametrize("shape", [(5, 12), (17, 18), (0, 4)])
def test_null_space_is_scipys(shape):
    """The same subspace as scipy's null_space (projectors equal), orthonormal, and annihilated by A."""
    rng = np.random.default_rng(shape[0])
    A = rng.standard_normal(shape)
    if shape[0] > 2:
        A[2] = A[0] + A[1]  # a dependent row: one more null direction
    N = dense.null_space(A, rcond=1e-10)
    ref = la.null_space(A, rcond=1e-10)
    assert N.shape == ref.shape
    assert np.allclose(N.T @ N, np.eye(N.shape[1]), atol=1e-13)
    assert np.max(np.abs(A @ N), initial=0.0) < 1e-12
    assert np.allclose(N @ N.T, ref @ ref.T, atol=1e-12)


def test_generalized_eigh_is_scipys():
    """K z = w2 M z with M positive definite: scipy's eigenvalues, M-orthonormal vectors solving the problem;
    a mass matrix that is not positive definite raises LinAlgError, as scipy's does."""
    rng = np.random.default_rng(5)
    X = rng.standard_normal((30, 30))
    K = X + X.T
    Y = rng.standard_normal((30, 30))
    M = Y @ Y.T + 30 * np.eye(30)
    w2, Z = dense.generalized_eigh(K, M)
    ref = la.eigh(K, M, eigvals_only=True)
    assert np.allclose(w2, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    assert np.allclose(Z.T @ M @ Z, np.eye(30), atol=1e-12)
    assert np.allclose(K @ Z, M @ Z * w2, atol=1e-10 * np.max(np.abs(K)))
    with pytest.raises(np.linalg.LinAlgError):
        dense.generalized_eigh(K, K)


@pytest.mark.parametrize("link_model", ["lpm", "fe"])
@pytest.mark.parametrize("pattern", ["FFR-RR", "RRR-RR"])
def test_dense_jacobian_is_the_sparse_one_bit_for_bit(link_model, pattern):
    """``JacobianAssembler.dense`` (no scipy) against ``matrix().toarray()``: the same bits, signs of zeros
    included, on the thesis six-bar and on a model with every kind of element (prismatic and slide rows)."""
    study = with_link_model(load_study("studies/thesis.yaml"), link_model)
    models = [build(study, pattern, reference=ramp_reference(1.0)).model, every_element_model()]
    for model in models:
        jac = eq.JacobianAssembler(model)
        q = mb.assemble(model) + 1e-3 * np.random.default_rng(2).standard_normal(model.n_coordinates)
        data = jac.values(model, q)
        D, S = jac.dense(data), jac.matrix(data).toarray()
        assert D.tobytes() == S.tobytes()
