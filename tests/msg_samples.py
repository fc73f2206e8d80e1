"""One distinctive instance of every ltl_coord_msgs message type (for the DDS exchange test).

Values are chosen so that a swapped, truncated or zeroed field shows: distinct numbers per field,
negative values, large integers, non-ASCII text, non-empty arrays.
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Vector3
from std_msgs.msg import Header

from ltl_coord_msgs import msg as m


def _header(sec: int) -> Header:
    return Header(stamp=Time(sec=sec, nanosec=123_456_789), frame_id="world")


def _step(point: str, services: list[str], xyz: tuple[float, float, float]) -> m.PlanStep:
    return m.PlanStep(point=point, position=Point(x=xyz[0], y=xyz[1], z=xyz[2]), services=services)


def sample_messages() -> dict[str, object]:
    """type name -> message instance."""
    return {
        "AgentState": m.AgentState(
            header=_header(11),
            agent_id=3,
            step=2**40 + 7,
            position=Point(x=1.25, y=-2.5, z=3.75),
            velocity=Vector3(x=-0.125, y=0.0625, z=9.5),
            radius=1.0,
            turns_completed=17,
        ),
        "Observation": m.Observation(
            header=_header(12),
            agent_id=2,
            step=99,
            position=Point(x=0.25, y=-0.5, z=1.75),
            velocity=Vector3(x=0.125, y=-0.0625, z=0.0),
            radius=0.5,
            sensing_radius=4.0,
            turns_completed=3,
            neighbor_ids=[1, 5, 4],
            neighbor_positions=[
                Point(x=0.5, y=1.5, z=2.5),
                Point(x=-3.0, y=-2.0, z=-1.0),
                Point(x=7.0, y=8.0, z=9.0),
            ],
            neighbor_velocities=[
                Vector3(x=0.0, y=0.25, z=-0.25),
                Vector3(x=1.0, y=0.0, z=0.0),
                Vector3(x=-2.5, y=3.5, z=4.5),
            ],
            neighbor_radii=[1.0, 0.75, 1.5],
            neighbor_sensing_radii=[4.0, 3.5, 5.0],
        ),
        "ControlInput": m.ControlInput(
            header=_header(13),
            agent_id=4,
            step=123456,
            force=Vector3(x=3.5, y=-4.25, z=5.125),
            mode=m.ControlInput.MODE_ACTIVE,
            event_turn=42,
            a_hat=0.375,
            kappa=3,
            plan_index=2,
            goal_distance=1.625,
            failsafe_gravity=Vector3(x=0.0, y=0.0, z=-14.715),
            failsafe_kv=37.5,
            failsafe_kp=812.25,
            failsafe_stop_distance=0.0375,
            brake=True,
        ),
        "GoalReached": m.GoalReached(
            header=_header(14),
            agent_id=5,
            turn=8,
            step=77_001,
            plan_index=3,
            point="c4",
            position=Point(x=0.0, y=-6.0, z=2.0),
            services=["m5", "ünïcødé_service"],
        ),
        "PlanStep": _step("c1", ["r1"], (10.0, 10.0, 10.0)),
        "Plan": m.Plan(
            header=_header(15),
            agent_id=1,
            formula="G F (r1 & X (g1 & X (m1 & X b1)))",
            prefix=[_step("c2", ["b1"], (-5.0, 0.0, 5.0))],
            suffix=[
                _step("c1", ["r1"], (10.0, 10.0, 10.0)),
                _step("c3", ["g1"], (5.0, -2.0, -7.0)),
                _step("c4", [], (0.0, -6.0, 2.0)),
            ],
            prefix_cost=12.5,
            suffix_cost=65.25,
            total_cost=77.75,
            beta=1.0,
        ),
        "AgentStatus": m.AgentStatus(
            header=_header(16),
            agent_id=2,
            step=5000,
            priority=2,
            kappa=1,
            plan_index=1,
            turns_applied=6,
            mode=m.AgentStatus.MODE_PASSIVE,
            goal_point="c2",
            goal_position=Point(x=-5.0, y=0.0, z=5.0),
            goal_distance=6.5,
            a_hat=0.0375,
            min_beta_col=0.875,
            min_beta_con=0.3125,
            dropped_messages=2,
        ),
        "MonitorStatus": m.MonitorStatus(
            header=_header(17),
            step=100_000,
            min_clearance=0.4375,
            min_clearance_pair=[1, 3],
            max_edge_ratio=0.96875,
            max_edge_pair=[3, 4],
            collisions=0,
            connectivity_breaks=1,
            nonfinite=0,
            late_commands=12,
            missing_commands=3,
            braked_agents=[2, 5],
        ),
    }
