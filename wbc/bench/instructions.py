"""A fixed amount of controller work, for instruction counts under valgrind.

``python -m wbc.bench.instructions --backend qp --support two_feet --steps N`` builds the
23-joint iCub and one bench case (:mod:`wbc.bench.cases`), runs 50 warm-up steps, then ``N``
timed-bench-like steps (``RobotModel.snapshot`` + ``Controller.step``, cycling through the
case's 64 states). Under ``valgrind --tool=callgrind`` the difference of the instruction
totals of ``--steps N`` and ``--steps 0``, divided by ``N``, is the cost of one step in
instructions: unlike wall time, it does not depend on what else the machine is doing.
"""

from __future__ import annotations

import argparse
import sys

from wbc.backends import Controller, make_backend
from wbc.bench.cases import SUPPORTS, make_case
from wbc.bench.steps import foot_cones
from wbc.robot import load_robot

WARMUP_STEPS = 50


def run(model_name: str, backend: str, support: str, steps: int) -> None:
    """Build the case and run ``WARMUP_STEPS + steps`` control steps."""
    robot = load_robot(model_name)
    cones = foot_cones(robot)
    case = make_case(robot.model, support, cones)
    controller = Controller(robot.model, make_backend(backend), cones)
    for i in range(WARMUP_STEPS + steps):
        k = i % case.n_states
        state = robot.model.snapshot(case.qs[k], case.vs[k])
        controller.step(state, case.measured, case.reference, case.active, 0.01, 0.01 * i)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(prog="python -m wbc.bench.instructions", description=__doc__)
    parser.add_argument("--model", default="iCubGazeboV2_5")
    parser.add_argument("--backend", default="qp", help="a registered backend name")
    parser.add_argument("--support", default="two_feet", choices=sorted(SUPPORTS))
    parser.add_argument("--steps", type=int, default=500, help="steps after the warm-up")
    args = parser.parse_args(argv)
    if args.steps < 0:
        parser.error("--steps must be >= 0")
    run(args.model, args.backend, args.support, args.steps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
