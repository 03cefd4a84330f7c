"""Tests of the controller's dense linear algebra (``fmu_controller/c/linalg.c``) against numpy."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

from clib import core_library, ptr

LA_MAXDIM = 48


@pytest.fixture(scope="module")
def lib():
    lib = core_library("two_arm_humanoid", sources=("linalg.c", "rbd.c"))
    for name in ("la_cholesky", "la_svd"):
        getattr(lib, name).restype = ctypes.c_int
    return lib


def _rng(seed=0):
    return np.random.default_rng(seed)


@pytest.mark.parametrize("m,k,n", [(1, 1, 1), (3, 4, 5), (6, 6, 6), (12, 14, 9), (48, 48, 48)])
def test_matmul_variants(lib, m, k, n):
    rng = _rng(m + 10 * k + 100 * n)
    A, B = rng.standard_normal((m, k)), rng.standard_normal((k, n))
    C = np.zeros((m, n))
    lib.la_matmul(m, k, n, ptr(A), ptr(B), ptr(C))
    np.testing.assert_allclose(C, A @ B, rtol=0, atol=1e-13)
    At = np.ascontiguousarray(A.T)  # k x m
    C[:] = np.nan
    lib.la_matmul_tn(m, k, n, ptr(At), ptr(B), ptr(C))
    np.testing.assert_allclose(C, A @ B, rtol=0, atol=1e-13)
    Bt = np.ascontiguousarray(B.T)  # n x k
    C[:] = np.nan
    lib.la_matmul_nt(m, k, n, ptr(A), ptr(Bt), ptr(C))
    np.testing.assert_allclose(C, A @ B, rtol=0, atol=1e-13)


@pytest.mark.parametrize("m,n", [(1, 1), (3, 7), (7, 3), (14, 14)])
def test_matvec(lib, m, n):
    rng = _rng(m * n)
    A, x, u = rng.standard_normal((m, n)), rng.standard_normal(n), rng.standard_normal(m)
    y = np.full(m, np.nan)
    lib.la_matvec(m, n, ptr(A), ptr(x), ptr(y))
    np.testing.assert_allclose(y, A @ x, rtol=0, atol=1e-13)
    z = np.full(n, np.nan)
    lib.la_matvec_t(m, n, ptr(A), ptr(u), ptr(z))
    np.testing.assert_allclose(z, A.T @ u, rtol=0, atol=1e-13)


@pytest.mark.parametrize("n", [1, 2, 6, 14, 48])
def test_cholesky_solve(lib, n):
    rng = _rng(n)
    X = rng.standard_normal((n, n))
    A = X @ X.T + n * np.eye(n)
    b = rng.standard_normal(n)
    L = A.copy()
    assert lib.la_cholesky(n, ptr(L)) == 0
    np.testing.assert_allclose(np.tril(L), np.linalg.cholesky(A), atol=1e-12)
    np.testing.assert_array_equal(np.triu(L, 1), np.triu(A, 1))  # upper triangle untouched
    x = b.copy()
    lib.la_cholesky_solve(n, ptr(L), ptr(x))
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12, atol=1e-13)


def test_cholesky_ill_conditioned_but_spd(lib):
    A = np.diag([1.0, 1e-8, 1e4])
    L = A.copy()
    assert lib.la_cholesky(3, ptr(L)) == 0
    b = np.array([1.0, 2.0, 3.0])
    lib.la_cholesky_solve(3, ptr(L), ptr(b))
    np.testing.assert_allclose(b, [1.0, 2e8, 3e-4], rtol=1e-12)


@pytest.mark.parametrize(
    "A",
    [
        np.array([[1.0, 2.0], [2.0, 1.0]]),  # indefinite
        np.array([[-1.0, 0.0], [0.0, 1.0]]),  # negative diagonal
        np.zeros((3, 3)),
        np.array([[1.0, 1.0], [1.0, 1.0]]),  # singular PSD
        np.array([[1.0, np.nan], [np.nan, 1.0]]),
        np.array([[np.inf, 0.0], [0.0, 1.0]]),
    ],
    ids=["indefinite", "negative", "zero", "singular", "nan", "inf"],
)
def test_cholesky_rejects_non_spd(lib, A):
    L = np.ascontiguousarray(A.copy())
    assert lib.la_cholesky(A.shape[0], ptr(L)) == -1


def _svd(lib, A):
    m, n = A.shape
    r = min(m, n)
    U, s, V = np.full((m, r), np.nan), np.full(r, np.nan), np.full((n, r), np.nan)
    rc = lib.la_svd(m, n, ptr(np.ascontiguousarray(A)), ptr(U), ptr(s), ptr(V))
    return rc, U, s, V


def _low_rank(rng, m, n, rank):
    if rank == 0:
        return np.zeros((m, n))
    return rng.standard_normal((m, rank)) @ rng.standard_normal((rank, n))


@pytest.mark.parametrize(
    "m,n,rank",
    [(1, 1, 1), (1, 7, 1), (7, 1, 1), (3, 5, 3), (5, 3, 3), (6, 6, 6), (9, 12, 9), (12, 9, 9), (12, 14, 12),
     (14, 12, 12), (6, 6, 4), (9, 14, 5), (14, 9, 5), (12, 12, 11), (4, 4, 0), (48, 48, 48), (40, 48, 30)],
)
def test_svd_random(lib, m, n, rank):
    rng = _rng(1000 * m + 10 * n + rank)
    A = _low_rank(rng, m, n, rank)
    rc, U, s, V = _svd(lib, A)
    r = min(m, n)
    assert rc == 0
    scale = max(np.linalg.norm(A, 2), 1.0)
    np.testing.assert_allclose(U @ np.diag(s) @ V.T, A, atol=1e-13 * scale * max(m, n))
    np.testing.assert_allclose(s, np.linalg.svd(A, compute_uv=False), atol=1e-13 * scale * max(m, n))
    assert np.all(np.diff(s) <= 0), "singular values must be descending"
    assert np.all(s >= 0)
    np.testing.assert_allclose(U.T @ U, np.eye(r), atol=1e-12)
    np.testing.assert_allclose(V.T @ V, np.eye(r), atol=1e-12)


def test_svd_graded_and_repeated(lib):
    """Widely spread and repeated singular values (an orthogonal matrix times a diagonal)."""
    rng = _rng(5)
    Qa, _ = np.linalg.qr(rng.standard_normal((8, 8)))
    Qb, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    sv = np.array([1e6, 1.0, 1.0, 1e-3, 1e-9, 0.0])
    A = Qa[:, :6] @ np.diag(sv) @ Qb.T
    rc, U, s, V = _svd(lib, A)
    assert rc == 0
    np.testing.assert_allclose(s, sv, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(U @ np.diag(s) @ V.T, A, atol=1e-9)
    np.testing.assert_allclose(U.T @ U, np.eye(6), atol=1e-12)
    np.testing.assert_allclose(V.T @ V, np.eye(6), atol=1e-12)


def test_svd_pseudoinverse_matches_numpy(lib):
    """The SVD gives numpy's pseudoinverse of a wide, rank-deficient matrix (how the law uses it)."""
    rng = _rng(9)
    A = _low_rank(rng, 9, 12, 7)
    rc, U, s, V = _svd(lib, A)
    tol = 1e-10 * s[0]
    sinv = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0), 0.0)
    np.testing.assert_allclose(V @ np.diag(sinv) @ U.T, np.linalg.pinv(A, rcond=1e-10), atol=1e-10)


@pytest.mark.parametrize("m,n", [(0, 3), (3, 0), (LA_MAXDIM + 1, 3), (3, LA_MAXDIM + 1)])
def test_svd_rejects_bad_dimensions(lib, m, n):
    A = np.ones((max(m, 1), max(n, 1)))
    r = max(min(m, n), 1)
    U, s, V = np.zeros((max(m, 1), r)), np.zeros(r), np.zeros((max(n, 1), r))
    assert lib.la_svd(m, n, ptr(A), ptr(U), ptr(s), ptr(V)) == -1


@pytest.mark.parametrize("m,n,k", [(24, 26, 4), (33, 39, 3), (22, 27, 2), (26, 24, 4), (39, 33, 3), (14, 12, 2),
                                   (12, 14, 3), (48, 48, 2)])
def test_svd_exact_zero_columns(lib, m, n, k):
    """Every k-th column exactly zero: rows at rounding-noise level must not stall convergence (rc 0)."""
    rng = _rng(m * n + k)
    A = rng.uniform(-1.0, 1.0, (m, n))
    A[:, ::k] = 0.0
    rc, U, s, V = _svd(lib, A)
    r = min(m, n)
    assert rc == 0
    np.testing.assert_allclose(U @ np.diag(s) @ V.T, A, atol=1e-13 * max(m, n))
    np.testing.assert_allclose(s, np.linalg.svd(A, compute_uv=False), atol=1e-13 * max(m, n))
    np.testing.assert_allclose(U.T @ U, np.eye(r), atol=1e-12)
    np.testing.assert_allclose(V.T @ V, np.eye(r), atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_svd_random_sparse_patterns(lib, seed):
    """Random shapes with random zero patterns (as selection matrices and masks produce)."""
    rng = _rng(100 + seed)
    for _ in range(8):
        m, n = rng.integers(1, LA_MAXDIM + 1, 2)
        A = rng.standard_normal((m, n)) * (rng.random((m, n)) < rng.uniform(0.2, 1.0))
        rc, U, s, V = _svd(lib, A)
        assert rc == 0, (m, n)
        np.testing.assert_allclose(U @ np.diag(s) @ V.T, A, atol=1e-12 * max(m, n))
        np.testing.assert_allclose(s, np.linalg.svd(A, compute_uv=False), atol=1e-12 * max(m, n))
