"""The scripted hand's compiled geometry equals its Python formulation, bit for bit."""

from __future__ import annotations

import numpy as np
from reference_hand import quat_z_to, spot, wrist

from safetouch import jit

KERNELS = "safetouch.sim.hand_kernels"


def _rotation(rng: np.random.Generator) -> np.ndarray:
    """A random rotation matrix (3, 3) (QR of a Gaussian matrix, det +1)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def test_spot_and_wrist_pose_equal_the_python_formulation() -> None:
    jit.warm_up(KERNELS)
    k = jit.kernels(KERNELS)
    rng = np.random.default_rng(14)
    nbody, nmocap = 4, 3
    for i in range(300):
        xmat = np.stack([_rotation(rng).ravel() for _ in range(nbody)])
        xpos = rng.normal(size=(nbody, 3))
        body, mocap = int(rng.integers(nbody)), int(rng.integers(nmocap))
        direction, axis = _unit(rng), _unit(rng)
        if i % 50 == 0:  # a normal straight down: the quaternion's special case
            xmat[body] = np.eye(3).ravel()
            direction, axis = np.array([0.0, 0.6, -0.8]), np.array([0.0, 1.0, 0.0])
        spot_axis = rng.normal(size=3) * 0.1
        radius, off = float(rng.uniform(0.02, 0.1)), float(rng.uniform(0.0, 0.1))
        approach = float(rng.choice([0.0, 0.4]))
        t = float(rng.uniform(0.0, 0.8))
        cuff = (body, direction, axis, spot_axis, radius)
        out = np.zeros(6)
        k.spot_into(xmat, xpos, cuff, out)
        args = (direction.tolist(), axis.tolist(), spot_axis.tolist(), radius)
        p, inward = spot(xmat[body], xpos[body], *args)
        assert out.tolist() == [*p, *inward]
        mocap_pos, mocap_quat = np.full((nmocap, 3), 9.0), np.full((nmocap, 4), 9.0)
        k.place_hand(t, xmat, xpos, cuff, off, approach, mocap, mocap_pos, mocap_quat, np.zeros(6))
        assert mocap_pos[mocap].tolist() == list(wrist(p, inward, off, t, approach))
        assert mocap_quat[mocap].tolist() == quat_z_to(inward).tolist()
        if i % 50 == 0:
            assert mocap_quat[mocap].tolist() == [0.0, 1.0, 0.0, 0.0]
        others = np.arange(nmocap) != mocap
        assert (mocap_pos[others] == 9.0).all() and (mocap_quat[others] == 9.0).all()
    # the turn onto −z and one beside it
    for d in ((0.0, 0.0, -1.0), (1e-7, 0.0, -(1 - 5e-15))):
        q = np.zeros(4)
        k.quat_z_to_into(*d, q)
        assert q.tolist() == quat_z_to(d).tolist()
