"""Runs the peer pyctr in its own scratch venv: JSON cases on stdin, tips and times on stdout.

Executed by :mod:`ctr_tools.bench.ctr3d` with the scratch venv's interpreter; it imports pyctr
only (never ctr). Input::

    {"tubes": [{"L", "straight_length", "kappa", "E", "G", "r_inner", "r_outer"}, ..],
     "cases": [{"alpha", "beta", "wrench", "step_size", "rtol", "atol", "repeats"}, ..]}

pyctr's conventions are used as they are (``wrench`` is what ``push_end`` takes: it imposes
n(L) = -wrench[:3] and the body-frame tip moment -wrench[3:]; beta is a fraction of L). With
``rtol``/``atol`` set, its LSODA integrations are run at those tolerances and its root finder
at a matching ``xtol``; null keeps pyctr's defaults.
"""
import functools
import json
import sys
import time

import numpy as np


def _robot(tubes):
    from pyctr.cosserat_rod_force_along import CurvedCosseratRodExt
    from pyctr.robots import ConcentricTubeContinuumRobot

    rods = []
    for tube in tubes:
        params = {**tube, "curved_len": tube["L"] - tube["straight_length"], "rho": 0.0,
                  "g": 0.0, "s": 1e-3}
        rod = CurvedCosseratRodExt(params)
        rod.set_initial_conditions(np.zeros((1, 3)), np.eye(3))
        rods.append(rod)
    return ConcentricTubeContinuumRobot(rods)


def _tolerances(rtol, atol):
    """Patch the integrator and root finder pyctr calls (for this process only)."""
    import scipy
    from pyctr import robots

    if rtol is None:
        robots.integrate = scipy.integrate
        robots.sc = scipy
        return
    patched_integrate = type(sys)("integrate_tight")
    patched_integrate.solve_ivp = functools.partial(scipy.integrate.solve_ivp, rtol=rtol,
                                                    atol=atol)
    patched_optimize = type(sys)("optimize_tight")
    patched_optimize.root = functools.partial(scipy.optimize.root, options={"xtol": rtol,
                                                                           "ftol": rtol})
    robots.integrate = patched_integrate
    robots.sc = type(sys)("sc_tight")
    robots.sc.optimize = patched_optimize


def run_case(robot, case):
    _tolerances(case.get("rtol"), case.get("atol"))
    robot.rotate(case["alpha"])
    robot.translate(case["beta"])
    times, cpu_times = [], []
    for _ in range(case.get("repeats", 1)):
        start, cpu_start = time.perf_counter(), time.thread_time()
        positions, orientations, *_ = robot.push_end(np.asarray(case["wrench"], float),
                                                     case["step_size"])
        times.append(time.perf_counter() - start)
        cpu_times.append(time.thread_time() - cpu_start)
    return {"tip": positions[-1].tolist(), "rotation": orientations[-1].tolist(),
            "time_s": min(times), "cpu_s": min(cpu_times)}


def main():
    request = json.load(sys.stdin)
    robot = _robot(request["tubes"])
    print(json.dumps({"cases": [run_case(robot, case) for case in request["cases"]]}))


if __name__ == "__main__":
    main()
