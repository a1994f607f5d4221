"""The clearance query's compiled pruning order equals its numpy formulation."""

from __future__ import annotations

import mujoco
import numpy as np
from reference_clearances import nearest_first as nearest_first_numpy

from safetouch import jit
from safetouch.model.robot import load_robot
from safetouch.sim.runner import Clearances
from safetouch.sim.scenario import load_scenario
from safetouch.sim.world import build_world


def test_gaps_and_order_equal_the_numpy_formulation() -> None:
    scenario = load_scenario("fig8")
    robot = load_robot(scenario.robot)
    world = build_world(robot, scenario)
    d = mujoco.MjData(world.model)
    query = Clearances(world)
    k = jit.kernels("safetouch.sim.clearance_kernels")
    rng = np.random.default_rng(8)
    ((og, og_rbound),) = query.obstacles
    for q in robot.random_configuration(rng, 30):
        d.qpos[world.robot_qpos] = q
        mujoco.mj_forward(world.model, d)
        for r in (og_rbound, 0.0):  # 0: an unbounded obstacle, every geom queried
            unprunable = query.unprunable.copy()
            unprunable[rng.integers(0, unprunable.size)] = True
            gap = np.empty(query.geoms.size)
            args = (d.geom_xpos, query.geoms, query.rbound, unprunable, og, r)
            order = k.nearest_first(*args, gap)
            want_gap, want_order = nearest_first_numpy(*args)
            np.testing.assert_array_equal(gap, want_gap)
            np.testing.assert_array_equal(order, want_order)
        # ties and NaN sort as numpy's stable sort has them
        xpos = d.geom_xpos.copy()
        xpos[query.geoms[::3]] = xpos[query.geoms[0]]
        xpos[query.geoms[1::5]] = np.nan
        gap = np.empty(query.geoms.size)
        order = k.nearest_first(xpos, query.geoms, query.rbound * 0, query.unprunable, og, 1.0, gap)
        want_gap, want_order = nearest_first_numpy(
            xpos, query.geoms, query.rbound * 0, query.unprunable, og, 1.0
        )
        np.testing.assert_array_equal(gap, want_gap)
        np.testing.assert_array_equal(order, want_order)
        # the clearance is the exact distance of the nearest geom, pruning or not
        exact = min(
            mujoco.mj_geomDistance(world.model, d, int(g), og, 0.5, np.zeros(6))
            for g in query.geoms
        )
        assert query.of(d)[0] == exact
