"""The clearance query's compiled pruning order equals its numpy formulation, and its
bounds never exceed MuJoCo's exact distances."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
from reference_clearances import nearest_first as nearest_first_numpy

from safetouch import jit
from safetouch.model.robot import load_robot
from safetouch.sim.runner import Clearances
from safetouch.sim.scenario import ObstacleSpec, load_scenario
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
    segments = (query.geoms, query.half, query.radius, query.rbound)
    for q in robot.random_configuration(rng, 30):
        d.qpos[world.robot_qpos] = q
        mujoco.mj_forward(world.model, d)
        for r in (og_rbound, 0.0):  # 0: an unbounded obstacle, every geom queried
            unprunable = query.unprunable.copy()
            unprunable[rng.integers(0, unprunable.size)] = True
            gap = np.empty(query.geoms.size)
            args = (d.geom_xpos, d.geom_xmat, *segments, unprunable, og, r)
            order = k.nearest_first(*args, gap)
            want_gap, want_order = nearest_first_numpy(*args)
            np.testing.assert_array_equal(gap, want_gap)
            np.testing.assert_array_equal(order, want_order)
        # ties and NaN sort as numpy's stable sort has them
        xpos = d.geom_xpos.copy()
        xpos[query.geoms[::3]] = xpos[query.geoms[0]]
        xpos[query.geoms[1::5]] = np.nan
        gap = np.empty(query.geoms.size)
        args = (xpos, d.geom_xmat, query.geoms, query.half * 0, query.radius * 0, query.rbound * 0)
        order = k.nearest_first(*args, query.unprunable, og, 1.0, gap)
        want_gap, want_order = nearest_first_numpy(*args, query.unprunable, og, 1.0)
        np.testing.assert_array_equal(gap, want_gap)
        np.testing.assert_array_equal(order, want_order)
        # the clearance is the exact distance of the nearest geom, pruning or not
        exact = min(
            mujoco.mj_geomDistance(world.model, d, int(g), og, 0.5, np.zeros(6))
            for g in query.geoms
        )
        assert query.of(d)[0] == exact


def test_the_bounds_are_below_the_exact_distances() -> None:
    """Every geom's bound is at most MuJoCo's distance to a sphere or a capsule obstacle
    (beyond the query's 0.5 m range MuJoCo gives 0.5), for random arms and obstacles."""
    scenario = load_scenario("fig8")
    robot = load_robot(scenario.robot)
    rng = np.random.default_rng(9)
    k = jit.kernels("safetouch.sim.clearance_kernels")
    for kind in ("sphere", "capsule"):
        for _ in range(4):
            a = tuple(rng.uniform([-0.5, 0.0, 0.0], [0.5, 0.9, 0.8]).tolist())
            b = tuple((np.asarray(a) + rng.normal(0.0, 0.1, 3)).tolist())
            ob = ObstacleSpec("o", kind, a, b, float(rng.uniform(0.02, 0.1)), False)
            world = build_world(robot, replace(scenario, obstacles=(ob,)))
            d = mujoco.MjData(world.model)
            query = Clearances(world)
            ((og, og_rbound),) = query.obstacles
            for q in robot.random_configuration(rng, 10):
                d.qpos[world.robot_qpos] = q
                mujoco.mj_forward(world.model, d)
                gap = np.empty(query.geoms.size)
                args = (
                    d.geom_xpos,
                    d.geom_xmat,
                    query.geoms,
                    query.half,
                    query.radius,
                    query.rbound,
                )
                k.nearest_first(*args, query.unprunable, og, og_rbound, gap)
                exact = np.array(
                    [
                        mujoco.mj_geomDistance(world.model, d, int(g), og, 0.5, np.zeros(6))
                        for g in query.geoms
                    ]
                )
                far = exact >= 0.5
                assert (gap[~far] <= exact[~far] + 1e-9).all()
                # a capsule bound is tighter than the bounding spheres' gap
                sphere_gap = (
                    np.linalg.norm(d.geom_xpos[query.geoms] - d.geom_xpos[og], axis=1)
                    - query.rbound
                    - og_rbound
                )
                assert (gap >= sphere_gap - 1e-12).all()
