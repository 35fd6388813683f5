"""Mechanics benchmark: this solver against scipy solve_bvp in the same process.

Both are asked for the same tip accuracy: solve_bvp's tolerance is lowered until its tip is within
``TIP_ACCURACY`` of a converged reference (this solver on a fine grid, itself checked against
solve_bvp in the tests), and this solver's own error is reported next to its time.
"""
import time

import numpy as np

from ctr_sim.reference import contact_bvp, rod_bvp
from ctr_sim.robot import Robot
from ctr_sim.rod import solve_rod
from ctr_sim.tube import inner_tube

TIP_ACCURACY = 1e-9  # m
ROD_LOAD = (0.0075 * np.cos(2.0), 0.0075 * np.sin(2.0), 1e-4)   # 7.5 mN at 115 deg, 0.1 N.mm
CONTACT = dict(q1=0.010, q2=0.05, q3=0.027, ke=500.0)


def best_time(func, repeats, rounds=5):
    """Best (over rounds) mean time of one call in s: robust to a busy machine."""
    func()
    best = float("inf")
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(repeats):
            func()
        best = min(best, (time.perf_counter() - start) / repeats)
    return best


def _calibrated_bvp(solve, reference, quick):
    """solve_bvp's time at the loosest tolerance that meets TIP_ACCURACY."""
    for tol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
        tip = solve(tol)
        if np.max(np.abs(tip[:2] - reference[:2])) <= TIP_ACCURACY:
            return best_time(lambda: solve(tol), 1 if quick else 3, 2 if quick else 3), tol
    raise RuntimeError("solve_bvp did not reach the tip accuracy")


def run(quick=False):
    tube = inner_tube()
    repeats = 200 if quick else 2000
    reference_tip = solve_rod(tube, *ROD_LOAD, steps=1024).tip
    rod_time = best_time(lambda: solve_rod(tube, *ROD_LOAD), repeats)
    rod_error = float(np.max(np.abs(solve_rod(tube, *ROD_LOAD).tip[:2] - reference_tip[:2])))
    bvp_rod_time, bvp_rod_tol = _calibrated_bvp(
        lambda tol: rod_bvp(tube, *ROD_LOAD, tol=tol, max_nodes=200000)[0], reference_tip, quick)

    robot = Robot(tube)
    wall_x = robot.free_tip(CONTACT["q1"], CONTACT["q2"], CONTACT["q3"])[0] - 3e-4
    args = (CONTACT["q1"], CONTACT["q2"], CONTACT["q3"], wall_x, CONTACT["ke"])
    fine = Robot(tube, steps=1024).solve_contact(*args)
    contact = robot.solve_contact(*args)
    nearby = robot.solve_contact(CONTACT["q1"] - 1e-6, *args[1:])  # the previous 1 kHz tick
    contact_time = best_time(lambda: robot.solve_contact(*args), repeats)
    warm_time = best_time(lambda: robot.solve_contact(*args, warm_start=nearby), repeats)
    contact_error = float(np.max(np.abs(np.array(contact.tip[:2]) - fine.tip[:2])))
    bvp_contact_time, bvp_contact_tol = _calibrated_bvp(
        lambda tol: contact_bvp(tube.exposed(CONTACT["q3"]), *args[:2], *args[3:], tol=tol,
                                max_nodes=200000)[0], np.array(fine.tip), quick)

    forces = np.linspace(0.0, 7.5e-3, 11)
    angles = np.linspace(0.0, 2 * np.pi, 20, endpoint=False)
    moments = np.linspace(0.0, 0.2e-3, 31)
    f, a, m = np.meshgrid(forces, angles, moments, indexing="ij")
    fx, fy, mt = (f * np.cos(a)).ravel(), (f * np.sin(a)).ravel(), m.ravel()
    s_eval = np.linspace(0.0, tube.length, 31)  # the ends of 30 PRB segments
    batch_time = best_time(lambda: solve_rod(tube, fx, fy, mt, s_eval), 1, 3 if quick else 5)
    return {
        "rod_solve_s": rod_time,
        "rod_tip_error_m": rod_error,
        "rod_solve_bvp_s": bvp_rod_time,
        "rod_solve_bvp_tol": bvp_rod_tol,
        "rod_speedup_vs_solve_bvp": bvp_rod_time / rod_time,
        "contact_solve_s": contact_time,
        "contact_solve_warm_s": warm_time,
        "contact_tip_error_m": contact_error,
        "contact_solve_bvp_s": bvp_contact_time,
        "contact_solve_bvp_tol": bvp_contact_tol,
        "contact_speedup_vs_solve_bvp": bvp_contact_time / contact_time,
        "batch_loads": int(fx.size),
        "batch_s": batch_time,
        "batch_loads_per_s": fx.size / batch_time,
        # the compiled solver without the per-call Python API: one load of the batch
        "rod_batch_solve_per_load_s": batch_time / fx.size,
        "rod_batch_speedup_vs_solve_bvp": bvp_rod_time * fx.size / batch_time,
    }
