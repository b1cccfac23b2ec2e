"""Hazards on mob/mapper/hazard (geometry_msgs/PointStamped), as Astrobee's choreographer treats them.

One system, three MOVEs while a hazard is reported ahead of the robot as soon as it flies:
collision checking off -> ignored, SUCCESS; on without replanning -> the robot stops, OBSTACLE_DETECTED;
on with replanning -> HALTING, a replan around the hazard (a hazard_size keep-out cube, seen by the
planner on mob/mapper/zones), SUCCESS, and the flown path keeps the robot radius from the cube.
"""

from __future__ import annotations

import numpy as np
import pytest
from ros_helpers import hard_timeout, wait_for

from choreographer_sim.codes import MotionResponse, MotionState
from choreographer_sim.ros.system import SimSystem, to_parameters
from planner_scp.ros.env import reserve_domain_id

pytestmark = pytest.mark.ros

START = np.array([10.9, -7.0, 4.9])
Q = (0.0, 0.0, 0.0, 1.0)
FAR = np.array([10.9, -6.0, 4.9])
FAST_SIM = {"real_time_factor": 10.0, "telemetry_rate_hz": 20.0}


def _fly_with_hazard(system: SimSystem, goal: np.ndarray, hazard: np.ndarray, samples: list) -> tuple:
    from geometry_msgs.msg import PointStamped

    pub = system.client.create_publisher(PointStamped, "mob/mapper/hazard", 10)
    wait_for(lambda: pub.get_subscription_count() > 0, 10, "the choreographer's hazard subscription")
    gid = system.client.send_move([(tuple(goal), Q)])
    wait_for(lambda: system.choreographer.state is MotionState.CONTROLLING, 30, "the flight to start")
    msg = PointStamped()
    msg.header.frame_id = "world"
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in hazard)
    pub.publish(msg)
    while True:
        try:
            return system.client.wait_result(gid, timeout_s=0.05)
        except TimeoutError:
            samples.append(system.simulator.truth()[0:3].copy())


def test_a_hazard_is_ignored_stops_the_motion_or_is_replanned_around(tmp_path):
    chor = {"enable_collision_checking": False, "replanning_wait": 0.2, "hazard_size": 0.1}
    with (hard_timeout(150), reserve_domain_id() as lease,
          SimSystem(domain_id=lease.domain_id, record=False, planner_params={"num_knots": 25, "initial_guess": "cold"},
                    choreographer_params=chor, simulator_params=FAST_SIM) as system):
        system.wait_ready()
        mid = 0.5 * (START + FAR)
        # collision checking off: the hazard does not matter
        code, message, values = _fly_with_hazard(system, FAR, mid, [])
        assert code == MotionResponse.SUCCESS, message
        assert "hazards" not in values
        # on, no replanning: the robot is stopped at once and the motion ends OBSTACLE_DETECTED (-5)
        ok = system.choreographer.set_parameters(to_parameters({"enable_collision_checking": True}))
        assert all(r.successful for r in ok)
        code, message, values = _fly_with_hazard(system, START, mid, [])
        assert code == MotionResponse.OBSTACLE_DETECTED and "hazard detected at" in message, message
        assert values["hazards"] == "1" and values["replan_attempts"] == "0"
        stopped = system.simulator.truth()[0:3]
        assert np.linalg.norm(stopped - START) > 0.5  # it stopped near where it started, far from the goal
        # on, with replanning: halt, replan around the hazard, arrive
        ok = system.choreographer.set_parameters(to_parameters({"enable_replanning": True}))
        assert all(r.successful for r in ok)
        hazard = 0.5 * (stopped + START)
        samples: list[np.ndarray] = []
        code, message, values = _fly_with_hazard(system, START, hazard, samples)
        assert code == MotionResponse.SUCCESS, (message, values)
        assert values["hazards"] == "1" and values["replan_attempts"] == "1" and values["plan_keep_out_zones"] == "1"
        assert values["segments_flown"] == "2"
        assert np.linalg.norm(system.simulator.truth()[0:3] - START) < 0.05
        flown = np.array(samples)
        dist = np.linalg.norm(np.maximum(np.abs(flown - hazard) - 0.05, 0.0), axis=1)  # from the 0.1 m cube
        assert dist.size > 10 and float(dist.min()) > 0.26, float(dist.min())  # the robot sphere never touched it
        # the hazard lived as long as the motion: the zones the planner sees are back to the static ones
        wait_for(lambda: not system.planner.zones.obstacles, 5, "the hazard to leave mob/mapper/zones")
        assert len(system.planner.zones.keep_in) == 26  # Astrobee's ISS zones, the default of both
        # zones replaced at run time: the choreographer republishes them and the planner takes them
        zone_file = tmp_path / "jem.yaml"
        zone_file.write_text("keepin: [{name: jem_main, min: [9.8595, -9.2365, 3.7831], max: [11.995, -2.7532, 5.918]}]\n"
                             "keepout: [{name: rack, min: [11.5, -6.0, 4.0], max: [11.9, -5.5, 4.5]}]\n")
        ok = system.choreographer.set_parameters(to_parameters({"zones_file": str(zone_file)}))
        assert all(r.successful for r in ok)
        wait_for(lambda: len(system.planner.zones.keep_in) == 1 and system.planner.zones.keep_out_names == ("rack",),
                 5, "the planner to receive the new zones")
