"""The gripper-and-nut C-space the tests share (ex06's robot, a smaller domain)."""

import femnav as fn
from femnav.cspace import CSpace, RigidRobot


def gripper_space(ell: float = 2.0) -> CSpace:
    """A U-shaped gripper whose jaws close on a 1.1 × 1.1 nut at the origin."""
    robot = RigidRobot([fn.rectangle((-0.3, -1.05), (0.0, 1.05)),
                        fn.rectangle((0.0, 0.75), (1.2, 1.05)),
                        fn.rectangle((0.0, -1.05), (1.2, -0.75))],
                       grasp=fn.rectangle((0.0, -0.75), (1.2, 0.75)))
    return CSpace(robot, ((-3.1, -3.03), (3.07, 3.1)),
                  obstacles={"nut": fn.rectangle((-0.55, -0.55), (0.55, 0.55))},
                  target="nut", ell=ell)


def gripper_problem(cost: float = 1.0) -> fn.NavigationProblem:
    """ex06's parameters on :func:`gripper_space`, with collision (and wall) cost ``cost``."""
    return fn.NavigationProblem(gripper_space(), sigma=5.0, lam=0.1, alpha=0.02,
                                costs={"goal": 0.0, "obstacle": cost, "wall": cost})
