"""The compiled step of the arm angle α against its Python form (the oracle)."""

from __future__ import annotations

import math

import numpy as np
import reference_redundancy as ref
from hypothesis import given, settings
from hypothesis import strategies as st
from tests.control.control_helpers import CORA_Q0

import safetouch
from safetouch.control import ControllerConfig, redundancy
from safetouch.control.behaviours.elbow_motion import ElbowMotion
from safetouch.control.srs_resolver import SRSResolver
from safetouch.control.state import ControllerState
from safetouch.model import kinematics as kin
from safetouch.skin.cuff import SkinContact

CORA = safetouch.load_robot("cora")
CFG = ControllerConfig()
ELBOW = ElbowMotion(CORA, CFG, SRSResolver(CORA, CFG))


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from(["free", "edge", "full", "none"]),
    st.integers(0, 2),
    st.booleans(),
)
def test_the_compiled_alpha_step_is_the_python_one(
    seed: int, arc_kind: str, n_push: int, settling: bool
) -> None:
    rng = np.random.default_rng(seed)
    q = CORA_Q0 + rng.normal(0.0, 0.2, CORA.dof)
    q = np.clip(q, CORA.lower + 0.05, CORA.upper - 0.05)
    T, F = kin.fk_and_frames(CORA.chain, q)
    alpha = float(CORA.arm_angle(q))
    arc = {
        "free": (alpha - 1.0, alpha + 1.0),
        "edge": (alpha - 0.02, alpha + 0.5),
        "full": (-math.inf, math.inf),
        "none": None,
    }[arc_kind]
    cuff = CORA.description.cuffs[0]
    i = CORA.link_names.index(cuff.link)
    pushes = []
    for _ in range(n_push):
        point = cuff.origin + rng.uniform(0.1, 0.9) * cuff.length * cuff.axis
        normal = rng.normal(size=3)
        c = SkinContact(cuff.name, cuff.link, point, normal / np.linalg.norm(normal),
                        float(rng.uniform(0.0, 20.0)), 0, 0.0)  # fmt: skip
        pushes.append(c.in_base(F[i]))
    rate_prev, pref = float(rng.normal(0.0, 0.2)), alpha + float(rng.normal(0.0, 0.3))
    rate_in = float(rng.normal(0.0, 0.3))
    share = 0.5 * float(rng.choice([1.0, CFG.cycle.joint_speed_share]))
    prefix = q[: CORA.description.n_prefix].copy()
    points = np.array([b.point for b in pushes]).reshape(-1, 3)
    forces = np.array([b.force_vector for b in pushes]).reshape(-1, 3)
    s = ControllerState.empty(CORA.dof, CORA.description.n_prefix)
    s.alpha, s.alpha_pref, s.alpha_rate, s.settling = alpha, pref, rate_prev, settling
    s.prefix, s.q_ik = prefix, q
    redundancy.alpha_step(s, F, (points, forces), arc, rate_in, T, ELBOW._arm, share, ELBOW._params)
    got = (s.alpha, s.alpha_rate, s.alpha_pref, s.settling)
    want = ref.alpha_step(
        CORA, F, pushes, alpha, pref, rate_prev, settling, arc, rate_in, T, prefix, q,
        share, CFG.elbow, CFG.cycle.dt,
    )  # fmt: skip
    assert got[3] == want[3]
    np.testing.assert_allclose(got[:3], want[:3], rtol=0.0, atol=1e-12)
