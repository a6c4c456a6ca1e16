"""The antmaze pursuit point: where it lies on the planned path, and when it is used."""

import numpy as np
import pytest

from gcrsl.ant.policy import SHIPPED_WEIGHTS, AntPolicy
from gcrsl.control import AntWaypointController, PursuitPlanner, WaypointPlanner
from gcrsl.mazes import get_task

UMAZE = get_task("antmaze-umaze")  # 4 m cells; (1,1) → (3,1) goes right, down, then left


def centre(cell):
    return UMAZE.cell_to_xy(np.array(cell))


def targets(lookahead, xy, goal=(3, 1), planner=None):
    planner = planner or PursuitPlanner(UMAZE, len(xy), lookahead)
    planner.reset(np.arange(len(xy)), np.tile(centre(goal), (len(xy), 1)))
    return planner.targets(np.asarray(xy, dtype=np.float64))


def test_the_point_is_lookahead_metres_on_along_the_path():
    right, down = np.array([1.0, 0.0]), np.array([0.0, -1.0])
    start = centre((1, 1))
    # a straight run: 2 m on from the cell centre
    np.testing.assert_allclose(targets(2.0, [start])[0], start + 2 * right)
    # the distance counts from the robot's projection onto the path, not from the robot
    np.testing.assert_allclose(targets(2.0, [start + np.array([1.0, 0.5])])[0], start + 3 * right)
    # round a corner: 4 m to the next centre, 4 m to the corner cell's, then 1 m down
    np.testing.assert_allclose(targets(9.0, [start])[0], centre((1, 3)) + 1 * down)


def test_the_point_is_the_goal_in_the_goal_cell_and_past_the_path_end():
    goal_xy = centre((3, 1)) + np.array([0.7, -0.4])
    planner = PursuitPlanner(UMAZE, 2, 30.0)  # longer than the whole path
    planner.reset(np.arange(2), np.tile(goal_xy, (2, 1)))
    out = planner.targets(np.stack([centre((1, 1)), centre((3, 1)) + np.array([-1.0, 1.0])]))
    np.testing.assert_allclose(out, np.tile(goal_xy, (2, 1)))


def test_a_robot_whose_centre_is_in_a_wall_keeps_its_last_free_cell():
    planner = PursuitPlanner(UMAZE, 1, 2.0)
    before = targets(2.0, [centre((1, 2))], planner=planner)
    wall = centre((2, 2))  # the U's inner wall, below (1, 2)
    assert UMAZE.walls[2, 2]
    after = planner.targets(wall[None] + np.array([0.0, 1.9]))  # 0.1 m into the wall cell
    assert planner.cell[0] == UMAZE.cell_index(np.array((1, 2)))
    np.testing.assert_allclose(after, before)  # still heads right along the top corridor


def test_lookahead_zero_is_the_reference_waypoints_and_negative_is_refused():
    walker = AntPolicy.load(SHIPPED_WEIGHTS)
    assert isinstance(
        AntWaypointController(UMAZE, 2, walker, lookahead=0.0).planner, WaypointPlanner
    )
    assert isinstance(
        AntWaypointController(UMAZE, 2, walker, lookahead=3.0).planner, PursuitPlanner
    )
    with pytest.raises(
        ValueError, match=r"lookahead must be >= 0 metres \(0: waypoints\), got -1.0"
    ):
        AntWaypointController(UMAZE, 2, walker, lookahead=-1.0)
    with pytest.raises(ValueError, match="lookahead must be > 0 metres, got 0"):
        PursuitPlanner(UMAZE, 2, 0)
