"""A fixed amount of controller work, for instruction counts under valgrind.

``python -m benchmarks.instructions --backend qp --support two_feet --steps N`` builds the
23-joint iCub and one bench case (:mod:`benchmarks.cases`), runs 50 warm-up steps, then ``N``
bench-like steps (``RobotModel.snapshot`` + ``Controller.step``, cycling through the case's 64
states). It calls ``gc.collect()`` and ``os.sched_yield()`` right before the ``N`` steps
and ``os.sched_yield()`` right after them: under
``valgrind --tool=callgrind --dump-before=sched_yield`` the second dump holds exactly those
steps (:mod:`benchmarks.callgrind` runs it so). Unlike wall time, an instruction count does
not depend on what else the machine is doing.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys

from benchmarks.cases import SUPPORTS, make_case
from benchmarks.steps import NO_SOLVER, BackendSpec, foot_cones, make_cell_backend
from wbc.backends import Controller
from wbc.robot import load_robot

WARMUP_STEPS = 50


def run(model_name: str, backend: str, support: str, steps: int) -> None:
    """Build the case, run ``WARMUP_STEPS`` steps, then ``steps`` steps between two marks."""
    robot = load_robot(model_name)
    cones = foot_cones(robot)
    case = make_case(robot.model, support, cones)
    controller = Controller(robot.model, make_cell_backend(BackendSpec(backend, NO_SOLVER)), cones)
    snapshot, step = robot.model.snapshot, controller.step
    measured = dict(case.measured)

    def steps_from(first: int, count: int) -> None:
        # measured wrenches = the previous f*, as in the timed bench (benchmarks.steps)
        for i in range(first, first + count):
            k = i % case.n_states
            state = snapshot(case.qs[k], case.vs[k])
            output = step(state, measured, case.reference, case.active, 0.01, 0.01 * i)
            measured.update(output.wrenches)

    steps_from(0, WARMUP_STEPS)
    # the collector's schedule inside the window then depends on the window's work alone
    gc.collect()
    os.sched_yield()
    steps_from(WARMUP_STEPS, steps)
    os.sched_yield()


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.instructions", description=__doc__)
    parser.add_argument("--model", default="iCubGazeboV2_5")
    parser.add_argument(
        "--backend", default="qp", help="a registered backend name, or floor (benchmarks.floor)"
    )
    parser.add_argument("--support", default="two_feet", choices=sorted(SUPPORTS))
    parser.add_argument("--steps", type=int, default=500, help="steps after the warm-up")
    args = parser.parse_args(argv)
    if args.steps < 0:
        parser.error("--steps must be >= 0")
    run(args.model, args.backend, args.support, args.steps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
