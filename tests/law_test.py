"""Tests of the control-law building blocks in ``fmu_controller/c/law.c`` (through ctypes).

Oracles: numpy (SVD, rank, pseudoinverse), scipy's Rotation, and the defining properties
of the annihilator E (E G S_perp = 0, full rank) rather than its particular form.
"""
from __future__ import annotations

import ctypes

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from clib import core_library, ptr

INT_P = ctypes.POINTER(ctypes.c_int)

ROBOTS = {"two_arm_humanoid": (2, 6), "three_finger_hand": (3, 3)}  # nc, rows per contact
MASKS = {1: [1] * 6, 2: [1, 1, 1, 0, 0, 0], 3: [0, 0, 0, 1, 1, 1]}
CUSTOM = ([1, 0, 1, 0, 0, 1], [0, 0, 1, 0, 0, 0], [1, 1, 1, 1, 1, 0], [0, 1, 0, 1, 1, 1])


def _lib(robot: str) -> ctypes.CDLL:
    lib = core_library(robot)  # the robots ship with the package: a missing URDF is an error
    lib.law_sigma_inv.restype = ctypes.c_double
    lib.law_sigma_inv.argtypes = [ctypes.c_double] * 4
    return lib


def _annihilator(lib, nc, cr, task, mask, method, r):
    nx = nc * cr
    E = np.zeros(nx * nx)
    G = np.zeros(nx * 6)
    flag = ctypes.c_int(-1)
    m = (ctypes.c_int * 6)(*mask)
    rows = lib.law_test_annihilator(task, m, method, ptr(np.ascontiguousarray(r, float).ravel()), ptr(E), ptr(G),
                                    ctypes.byref(flag))
    return rows, E[: max(rows, 0) * nx].reshape(max(rows, 0), nx), G.reshape(nx, 6), flag.value


def _grasp_oracle(r: np.ndarray, cr: int) -> np.ndarray:
    """G from DESIGN.md sec. 3, written independently in numpy."""
    blocks = []
    for ri in r:
        sk = np.array([[0, -ri[2], ri[1]], [ri[2], 0, -ri[0]], [-ri[1], ri[0], 0]])
        blocks.append(np.hstack([np.eye(3), -sk]))
        if cr == 6:
            blocks.append(np.hstack([np.zeros((3, 3)), np.eye(3)]))
    return np.vstack(blocks)


CASES = [(rb, t, tuple(MASKS.get(t, [0] * 6)), meth) for rb in ROBOTS for t in (1, 2, 3) for meth in (0, 1)]
CASES += [(rb, 4, tuple(mk), meth) for rb in ROBOTS for mk in CUSTOM for meth in (0, 1)]


@pytest.mark.parametrize("robot,task,mask,method", CASES)
def test_annihilator_properties(robot, task, mask, method):
    lib = _lib(robot)
    nc, cr = ROBOTS[robot]
    rng = np.random.default_rng(7 + task + 10 * method)
    for trial in range(5):
        r = rng.normal(scale=0.2, size=(nc, 3))
        if trial == 0 and nc == 3:
            r -= r.mean(axis=0)  # O at the centroid (the captured default): gamma = 0
        if trial == 1 and nc == 3:
            r[1] = -0.7 * r[0]  # r1 x r2 = 0: the explicit form must renumber
        rows, E, G, explicit = _annihilator(lib, nc, cr, task, mask, method, r)
        sel = np.array(mask if task == 4 else MASKS[task], bool)
        p = int(sel.sum())
        nx = nc * cr
        np.testing.assert_allclose(G, _grasp_oracle(r, cr), atol=1e-15)
        Sperp = np.eye(6)[:, ~sel]
        assert rows == nx + p - 6
        assert np.abs(E @ G @ Sperp).max(initial=0.0) < 1e-12
        assert np.linalg.matrix_rank(E, tol=1e-9) == nx + p - 6
        expect_explicit = method == 0 and (p == 6 or tuple(sel.astype(int)) in (tuple(MASKS[2]), tuple(MASKS[3])))
        assert explicit == int(expect_explicit)
        if method == 1:  # numeric E has orthonormal rows
            np.testing.assert_allclose(E @ E.T, np.eye(rows), atol=1e-12)


def test_three_finger_explicit_matches_paper_form():
    """With r1 x r2 != 0 the explicit E is eq. (13) (alpha, beta, gamma of (12)), rows normalised."""
    lib = _lib("three_finger_hand")
    rng = np.random.default_rng(3)
    r = rng.normal(size=(3, 3))
    # make (1, 2) the best-conditioned pair so no renumbering happens
    r[2] = 0.1 * r[0] + 0.2 * r[1] + 0.05 * np.cross(r[0], r[1])
    rows, E, _, explicit = _annihilator(lib, 3, 3, 2, MASKS[2], 0, r)
    a, b, g = np.linalg.solve(np.column_stack([r[0], r[1], np.cross(r[0], r[1])]), r[2])

    def sk(v):
        return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])

    Z, I3 = np.zeros(3), np.eye(3)
    E13 = np.vstack([
        np.hstack([r[0], Z, Z]), np.hstack([Z, r[1], Z]), np.hstack([r[1], r[0], Z]),
        np.hstack([a * I3 - g * sk(r[1]), b * I3 + g * sk(r[0]), -I3]),
    ])
    assert explicit == 1 and rows == 6
    E13 /= np.linalg.norm(E13, axis=1, keepdims=True)  # law.c scales the rows to unit length
    np.testing.assert_allclose(E, E13, atol=1e-12)


def test_collinear_fingers_fall_back_to_numeric():
    lib = _lib("three_finger_hand")
    r = np.array([[0.1, 0, 0], [-0.05, 0, 0], [0.02, 0, 0]])
    rows, E, G, explicit = _annihilator(lib, 3, 3, 2, MASKS[2], 0, r)
    assert explicit == 0
    # G S_perp has rank 2 here, so the left null space has 7 dimensions
    assert rows == 7 and np.abs(E @ G[:, 3:]).max() < 1e-12


def _pinv_c(lib, A, b, z, smin, lmax):
    m, n = A.shape
    x, y, s = np.zeros(n), np.zeros(n), np.zeros(m)
    rank = lib.law_test_pinv(m, n, ptr(np.ascontiguousarray(A)), ptr(b.copy()), ptr(z.copy()),
                             ctypes.c_double(smin), ctypes.c_double(lmax), ptr(x), ptr(y), ptr(s))
    return rank, x, y, s


def _pinv_oracle(A, b, smin, lmax):
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    inv = np.zeros_like(s)
    tol = 1e-9 * s.max()
    for k, sk in enumerate(s):
        if sk <= tol:
            continue
        if sk >= smin:
            inv[k] = 1 / sk
        else:
            lam2 = lmax**2 * (1 - (sk / smin) ** 2)
            inv[k] = sk / (sk**2 + lam2)
    return Vt.T @ (inv * (U.T @ b)), Vt[s > tol]


@pytest.mark.parametrize("m,n", [(6, 14), (9, 14), (12, 14), (9, 12), (6, 12)])
def test_pinv_full_rank_is_exact(m, n):
    lib = _lib("two_arm_humanoid")
    rng = np.random.default_rng(m * n)
    A, b, z = rng.normal(size=(m, n)), rng.normal(size=m), rng.normal(size=n)
    rank, x, y, s = _pinv_c(lib, A, b, z, 1e-3, 1e-2)
    Ap = np.linalg.pinv(A)
    assert rank == m
    np.testing.assert_allclose(np.sort(s)[::-1], np.linalg.svd(A, compute_uv=False), rtol=1e-12)
    np.testing.assert_allclose(x, Ap @ b, atol=1e-12)
    np.testing.assert_allclose(y, z - Ap @ (A @ z), atol=1e-12)


@pytest.mark.parametrize("sing", [5e-4, 1e-5, 1e-12, 0.0])
def test_pinv_regularised_near_singular(sing):
    """A with one small singular value: damped inverse as documented, N keeps no retained direction."""
    lib = _lib("two_arm_humanoid")
    rng = np.random.default_rng(11)
    m, n = 9, 14
    U, _ = np.linalg.qr(rng.normal(size=(m, m)))
    V, _ = np.linalg.qr(rng.normal(size=(n, m)))
    s = np.linspace(2.0, 0.5, m)
    s[-1] = sing
    A = U @ np.diag(s) @ V.T
    b, z = rng.normal(size=m), rng.normal(size=n)
    smin, lmax = 1e-3, 1e-2
    rank, x, y, sc = _pinv_c(lib, A, b, z, smin, lmax)
    xo, Vr = _pinv_oracle(A, b, smin, lmax)
    assert rank == (m if sing > 1e-9 * 2.0 else m - 1)
    np.testing.assert_allclose(x, xo, atol=1e-9)
    assert np.all(np.isfinite(x)) and np.linalg.norm(x) <= np.linalg.norm(b) / smin
    # N z has no component along the retained row space, and N is an exact projector
    assert np.abs(Vr @ y).max() < 1e-10  # Jacobi stops at cosines ~1e-12
    _, _, y2, _ = _pinv_c(lib, A, b, y, smin, lmax)
    np.testing.assert_allclose(y2, y, atol=1e-12)


def test_sigma_inv_is_continuous_and_bounded():
    lib = _lib("two_arm_humanoid")
    smin, lmax = 1e-3, 1e-2
    s = np.linspace(1e-9, 3e-3, 2001)
    inv = np.array([lib.law_sigma_inv(v, 0.0, smin, lmax) for v in s])
    assert np.all(np.isfinite(inv)) and inv.max() <= 1 / smin * (1 + 1e-12)
    below, above = lib.law_sigma_inv(smin * (1 - 1e-9), 0.0, smin, lmax), lib.law_sigma_inv(smin, 0.0, smin, lmax)
    assert below == pytest.approx(above, rel=1e-6)
    assert lib.law_sigma_inv(1e-20, 1e-15, smin, lmax) == 0.0  # below the rank tolerance: truncated


# ---- rotations ------------------------------------------------------------------------------

def _R(lib, fn, v):
    out = np.zeros(9)
    getattr(lib, fn)(ptr(np.asarray(v, float).copy()), ptr(out))
    return out.reshape(3, 3)


def _vec(lib, fn, R):
    out = np.zeros(3)
    getattr(lib, fn)(ptr(np.ascontiguousarray(R, float).ravel().copy()), ptr(out))
    return out


def test_euler_xyz_convention_and_roundtrip():
    lib = _lib("two_arm_humanoid")
    rng = np.random.default_rng(5)
    for e in [*rng.uniform(-3, 3, size=(20, 3)) * [1, 0.5, 1], [np.pi / 2, 0, 0]]:
        R = _R(lib, "mat3_euler_xyz_to_R", e)
        # R = Rx(a) Ry(b) Rz(c): scipy intrinsic "XYZ"
        np.testing.assert_allclose(R, Rotation.from_euler("XYZ", e).as_matrix(), atol=1e-14)
        e2 = _vec(lib, "mat3_R_to_euler_xyz", R)
        np.testing.assert_allclose(_R(lib, "mat3_euler_xyz_to_R", e2), R, atol=1e-13)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.5, 2.0, 2.5, np.pi - 1e-3, np.pi - 1e-8])
def test_rotvec_log_exp(angle):
    lib = _lib("two_arm_humanoid")
    rng = np.random.default_rng(int(angle * 1000))
    for _ in range(5):
        a = rng.normal(size=3)
        a /= np.linalg.norm(a)
        v = angle * a
        R = Rotation.from_rotvec(v).as_matrix()
        np.testing.assert_allclose(_R(lib, "mat3_rotvec_to_R", v), R, atol=1e-14)
        np.testing.assert_allclose(_vec(lib, "mat3_rotvec", R), v, atol=1e-7 if angle > 3 else 1e-12)


def _spd_with_spectrum(rng, lam):
    Q, _ = np.linalg.qr(rng.standard_normal((len(lam), len(lam))))
    C = (Q * np.asarray(lam, float)) @ Q.T
    return 0.5 * (C + C.T)


@pytest.mark.parametrize("warm", [None, 1e-6, -1e-6, 3e-4, -3e-4, 0.5])
@pytest.mark.parametrize("case", ["random", "ill", "double_min", "near_double_min", "double_max", "equal",
                                  "singular", "tiny_scale"])
@pytest.mark.parametrize("m", [1, 2, 5, 9, 12])
def test_gram_extreme_eigenvalues_match_numpy(case, m, warm):
    """Extreme eigenvalues of J_hat J_hat^T as the Gram path computes them (Householder +
    Laguerre with a certified bracket, bisection fallback) against numpy's eigvalsh,
    including clustered and (near-)multiple extreme eigenvalues, where Laguerre is slowest.
    warm: relative offset of the warm start from the true extremes (outward > 0, inward < 0,
    which must fall back to the cold start); None: cold."""
    lib = _lib("two_arm_humanoid")
    rng = np.random.default_rng(100 * m + len(case))
    lam = {"random": rng.uniform(0.1, 3.0, m), "ill": np.geomspace(1e-6, 1.0, m),
           "double_min": np.r_[0.2, 0.2, rng.uniform(0.5, 2.0, m)][:m],
           "near_double_min": np.r_[0.2, 0.2 * (1 + 1e-9), rng.uniform(0.5, 2.0, m)][:m],
           "double_max": np.r_[rng.uniform(0.1, 1.0, m), 3.0, 3.0][-m:], "equal": np.full(m, 1.7),
           "singular": np.r_[0.0, rng.uniform(0.5, 2.0, m)][:m] if m > 1 else np.array([1.0]),
           "tiny_scale": 1e-8 * rng.uniform(0.1, 3.0, m)}[case]
    C = _spd_with_spectrum(rng, lam)
    ref = np.linalg.eigvalsh(C)
    lmin, lmax = ctypes.c_double(), ctypes.c_double()
    wp = None
    if warm is not None:
        wp = ptr(np.array([ref[0] * (1 - warm), ref[-1] * (1 + warm)]))
    assert lib.law_test_extremes(m, ptr(np.ascontiguousarray(C)), wp, ctypes.byref(lmin), ctypes.byref(lmax)) == 0
    tol = 1e-13 * ref[-1]
    assert lmin.value == pytest.approx(ref[0], rel=1e-9, abs=tol)
    assert lmax.value == pytest.approx(ref[-1], rel=1e-9, abs=tol)


@pytest.mark.parametrize("zero_cols", [list(range(7, 14)), [0, 3, 9], list(range(1, 14))])
def test_svd_rows_converges_with_zero_columns(zero_cols):
    """More rows than nonzero columns (a rank deficiency whose extra rows are rounding noise):
    the Jacobi sweeps stop early (they ran to the cap of 40 before) and the singular values
    are numpy's."""
    lib = _lib("two_arm_humanoid")
    m, n = 12, 14
    A = np.random.default_rng(11).normal(size=(m, n))
    A[:, zero_cols] = 0.0
    Ut, s, V = np.zeros(m * n), np.zeros(m), np.zeros(m * m)
    sweeps = lib.law_svd_rows(m, n, ptr(A), ptr(Ut), ptr(s), ptr(V), 0)
    assert sweeps <= 12
    ref = np.linalg.svd(A, compute_uv=False)
    np.testing.assert_allclose(np.sort(s)[::-1], ref, rtol=0, atol=1e-12 * ref[0])
    # the reconstruction A = V diag(s) Ut holds
    np.testing.assert_allclose(V.reshape(m, m) @ np.diag(s) @ Ut.reshape(m, n), A, atol=1e-12 * ref[0])
    # warm start from the result: one sweep
    assert lib.law_svd_rows(m, n, ptr(A), ptr(Ut), ptr(s), ptr(V), 1) <= 2
