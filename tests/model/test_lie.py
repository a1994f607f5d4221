"""Properties of the so(3)/se(3) maps (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from safetouch.model import lie

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
vec3 = arrays(np.float64, 3, elements=finite)
vec6 = arrays(np.float64, 6, elements=finite)
small_vec3 = arrays(np.float64, 3, elements=st.floats(-1e-5, 1e-5))


@given(vec3, vec3)
def test_hat_is_cross_product(w: np.ndarray, x: np.ndarray) -> None:
    np.testing.assert_allclose(lie.hat(w) @ x, np.cross(w, x), atol=1e-12)
    np.testing.assert_array_equal(lie.vee(lie.hat(w)), w)


@given(vec3)
def test_exp_so3_is_a_rotation(w: np.ndarray) -> None:
    R = lie.exp_so3(w)
    assert lie.is_rotation(R, tol=1e-10)
    # The axis is fixed by the rotation.
    np.testing.assert_allclose(R @ w, w, atol=1e-9)


@given(vec3)
def test_exp_so3_matches_rodrigues_series(w: np.ndarray) -> None:
    # Independent oracle: the matrix exponential as a truncated power series,
    # evaluated by scaling and squaring.
    W = lie.hat(w) / 2**10
    E, term = np.eye(3), np.eye(3)
    for k in range(1, 20):
        term = term @ W / k
        E = E + term
    for _ in range(10):
        E = E @ E
    np.testing.assert_allclose(lie.exp_so3(w), E, atol=1e-9)


@given(arrays(np.float64, 3, elements=st.floats(-3.1, 3.1)))
def test_log_inverts_exp(w: np.ndarray) -> None:
    if np.linalg.norm(w) >= np.pi - 1e-6:
        w = w * (np.pi - 1e-3) / np.linalg.norm(w)
    np.testing.assert_allclose(lie.log_so3(lie.exp_so3(w)), w, atol=1e-8)


@given(vec3)
def test_exp_log_round_trip_on_rotations(w: np.ndarray) -> None:
    R = lie.exp_so3(w)
    np.testing.assert_allclose(lie.exp_so3(lie.log_so3(R)), R, atol=1e-8)


def test_log_near_pi_recovers_axis() -> None:
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    for theta in (np.pi, np.pi - 1e-7, np.pi - 1e-4):
        w = lie.log_so3(lie.exp_so3(axis * theta))
        np.testing.assert_allclose(lie.exp_so3(w), lie.exp_so3(axis * theta), atol=1e-9)


@given(small_vec3)
def test_exp_so3_small_angles(w: np.ndarray) -> None:
    np.testing.assert_allclose(lie.exp_so3(w), np.eye(3) + lie.hat(w), atol=1e-9)


@given(vec6, st.floats(-5.0, 5.0))
def test_exp_se3_group_properties(xi: np.ndarray, t: float) -> None:
    T = lie.exp_se3(xi, t)
    assert lie.is_rotation(T[:3, :3], tol=1e-9)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])
    # exp(ξ(s + t)) = exp(ξ s) exp(ξ t): one-parameter subgroup.
    np.testing.assert_allclose(lie.exp_se3(xi, 2 * t), T @ T, atol=1e-8)
    np.testing.assert_allclose(lie.inverse(T) @ T, np.eye(4), atol=1e-9)


@given(vec3, vec3, st.floats(-6.3, 6.3))
def test_revolute_exp_rotates_about_the_axis_line(
    w: np.ndarray, q: np.ndarray, theta: float
) -> None:
    if np.linalg.norm(w) < 1e-3:
        return
    w = w / np.linalg.norm(w)
    T = lie.exp_se3(lie.revolute_twist(w, q), theta)
    # Points on the axis stay put; the rotation part is Rodrigues about ω.
    np.testing.assert_allclose(T[:3, :3] @ q + T[:3, 3], q, atol=1e-9)
    np.testing.assert_allclose(T[:3, 3], (np.eye(3) - T[:3, :3]) @ q, atol=1e-9)
    np.testing.assert_allclose(T[:3, :3], lie.exp_so3(w * theta), atol=1e-12)


@given(vec6, vec6)
def test_adjoint_maps_twists_like_conjugation(a: np.ndarray, xi: np.ndarray) -> None:
    T = lie.exp_se3(a)
    lhs = lie.hat_se3(lie.adjoint(T) @ xi)
    rhs = T @ lie.hat_se3(xi) @ lie.inverse(T)
    np.testing.assert_allclose(lhs, rhs, atol=1e-7)


def test_batched_shapes() -> None:
    w = np.random.default_rng(0).normal(size=(4, 5, 3))
    assert lie.exp_so3(w).shape == (4, 5, 3, 3)
    assert lie.exp_se3(np.concatenate([w, w], axis=-1)).shape == (4, 5, 4, 4)
    np.testing.assert_allclose(lie.exp_so3(w)[2, 3], lie.exp_so3(w[2, 3]))


def test_log_batched_mixes_small_and_near_pi_angles() -> None:
    axis = np.array([0.0, 0.6, 0.8])
    w = np.stack([axis * 0.0, axis * 1e-9, axis * 1.0, axis * (np.pi - 1e-6), axis * np.pi])
    R = lie.exp_so3(w)
    np.testing.assert_allclose(lie.exp_so3(lie.log_so3(R)), R, atol=1e-9)


@given(arrays(np.float64, (4, 3), elements=finite), arrays(np.float64, 3, elements=finite))
def test_cross_matches_numpy(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_allclose(lie.cross(a, b), np.cross(a, b), rtol=1e-12, atol=1e-12)


@given(vec3)
def test_single_and_batched_paths_agree(w: np.ndarray) -> None:
    R = lie.exp_so3(w)
    np.testing.assert_allclose(R, lie.exp_so3(w[None])[0], atol=1e-13)
    np.testing.assert_allclose(lie.log_so3(R), lie.log_so3(R[None])[0], atol=1e-10)


near_pi = st.builds(lambda a: np.array([np.pi - a, 0.0, 0.0]), st.floats(0.0, 2e-3))


@given(st.one_of(vec3, small_vec3, near_pi))
def test_the_compiled_rotation_helpers_are_the_numpy_maps(w: np.ndarray) -> None:
    """model.lie_kernels (one rotation, in kernels) against model.lie (the oracle): exp,
    and log away from θ = π and near it (the axis path)."""
    from safetouch.model import lie_kernels as lk

    E = np.empty((3, 3))
    lk.exp_so3_into(E, *w.tolist())
    np.testing.assert_allclose(E, lie.exp_so3(w), atol=1e-12)
    np.testing.assert_allclose(lk.log_so3(E), lie.log_so3(E), atol=1e-9)
