"""Spatial CTR benchmark: ctr3d against scipy solve_bvp in this process, and against the peer pyctr.

solve_bvp is asked for the same tip accuracy as ctr3d reaches (``TIP_ACCURACY`` from a fine-grid
ctr3d reference): its tolerance is lowered until it gets there. With a pyctr checkout (argument
or ``CTR_PYCTR_DIR``), pyctr is installed into a scratch venv outside the repository and run on
the same two-tube robot (tubes at beta = 0, as pyctr's beta is a fraction of the length):

- speed: one tip-loaded solve in a configuration where the models coincide (alpha = (0, pi),
  in-plane load), pyctr at its default tolerances with a step size (1 mm) that keeps every
  segment (its default 10 mm drops the 7 mm one), against ctr3d at the coarsest RK4 step whose
  tip error is still below pyctr's (``ctr3d_speedup_vs_pyctr``) and at ctr3d's default steps
  (``ctr3d_speedup_vs_pyctr_default_steps``, ctr3d then some 1e4 times more accurate); both
  timed in CPU time of the solving thread (pyctr runs in its own process);
- agreement where the models coincide (that case, the inner tube alone with nu = 0 under a
  spatial wrench, and the torsionally rigid limit), with pyctr's tolerances tightened;
- the difference once torsion is active (alpha = (0, 2), no load): pyctr fixes u_iz(0) = 0 and
  has no distal torsion condition.

Mapping to pyctr: its R(0) = I and alpha is absolute (= ours); it imposes n(L) = -w[:3] (base
frame) and the moment -w[3:] in its tip frame, so w = (-F, -R_L^T M) with R_L its tip frame,
which is ours turned back by alpha of the inner tube; its torsional stiffness of the inner tube
is EI (it takes u_1z = m_z / sum EI), so the single-tube case uses nu = 0.
"""
import json
import math
import os
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import numpy as np

from ctr_sim.ctr3d import solve_ctr3d
from ctr_sim.ctr3d_reference import ctr3d_bvp
from ctr_sim.ctr3d_robot import SpatialRobot, load_robot
from ctr_tools.bench.mechanics import best_time

TIP_ACCURACY = 1e-9  # m
ROBOT = "two_tube"
SPATIAL_CASE = ([0.0, 2.0], [-0.02, -0.005], [0.01, 0.005, 0.0, 0.0, 0.0, 1e-5])
PLANAR_CASE = ([0.0, math.pi], [0.0, 0.0], [-0.004, 0.0, 0.006, 0.0, 3e-5, 0.0])
SPATIAL_WRENCH = [0.01, -0.005, 0.003, 1e-5, -2e-5, 3e-5]
TORSION_ALPHA = [0.0, 2.0]
RIGID_SHEAR_FACTOR = 1e9
FINE_STEPS = 1024
PYCTR_STEP = 1e-3  # m
TIGHT = {"rtol": 1e-12, "atol": 1e-14}
#: RK4 step angles tried for the speed comparison at pyctr's accuracy (the default is 0.05).
MATCH_STEP_ANGLES = (0.05, 0.1, 0.2, 0.4, 0.8)
DEFAULT_VENV = Path("/tmp/pyctr-venv")
RUNNER = Path(__file__).with_name("pyctr_runner.py")


def best_cpu_time(func, repeats, rounds=5):
    """Best (over rounds) mean CPU time of one call in s, as the pyctr runner measures it:
    pyctr runs in another process, so wall time would compare two moments of a shared machine."""
    func()
    best = float("inf")
    for _ in range(rounds):
        start = time.thread_time()
        for _ in range(repeats):
            func()
        best = min(best, (time.thread_time() - start) / repeats)
    return best


def _calibrated_bvp(robot, case, reference, quick):
    """solve_bvp's time at the loosest tolerance that meets TIP_ACCURACY."""
    for tol in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
        tip = ctr3d_bvp(robot, *case, tol=tol)[0]
        if np.max(np.abs(tip - reference)) <= TIP_ACCURACY:
            return best_time(lambda: ctr3d_bvp(robot, *case, tol=tol), 1, 1 if quick else 3), tol
    raise RuntimeError("solve_bvp did not reach the tip accuracy")


def pyctr_python(checkout, venv=DEFAULT_VENV) -> Path:
    """Interpreter of a scratch venv with ``checkout`` installed (numpy/scipy/yaml: ours)."""
    python = Path(venv) / "bin" / "python"
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        # the same numpy and scipy as this process, so the comparison is of the methods only
        site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig."
                               "get_paths()['purelib'])"], check=True, capture_output=True,
                              text=True).stdout.strip()
        Path(site, "ctr-main-venv.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
        subprocess.run([str(python), "-m", "pip", "install", "-q", "rich"], check=True)
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", str(checkout)],
                   check=True)
    return python


def _pyctr_tubes(robot):
    return [{"L": t.length, "straight_length": t.straight_length,
             "kappa": 0.0 if t.is_straight else 1.0 / t.radius_base,
             "E": t.flexural_rigidity / (math.pi * (t.outer_diameter**4 - t.inner_diameter**4)
                                         / 64.0),
             "G": t.torsional_rigidity / (math.pi * (t.outer_diameter**4 - t.inner_diameter**4)
                                          / 32.0),
             "r_inner": t.inner_diameter / 2, "r_outer": t.outer_diameter / 2}
            for t in robot.tubes]


def _run_pyctr(python, robot, cases):
    request = {"tubes": _pyctr_tubes(robot), "cases": cases}
    done = subprocess.run([str(python), str(RUNNER)], input=json.dumps(request),
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout)["cases"]


def _pyctr_case(solution, alpha, wrench, tolerances, repeats=1):
    """pyctr's push_end wrench for our tip wrench, given our solution's tip frame."""
    frame = solution.tip_rotation @ np.array(
        [[math.cos(alpha[0]), math.sin(alpha[0]), 0], [-math.sin(alpha[0]), math.cos(alpha[0]), 0],
         [0, 0, 1]])
    wrench = np.asarray(wrench, float)
    pyctr_wrench = np.concatenate((-wrench[:3], -frame.T @ wrench[3:]))
    return {"alpha": list(alpha), "beta": [0.0] * len(alpha), "wrench": pyctr_wrench.tolist(),
            "step_size": PYCTR_STEP, "rtol": tolerances.get("rtol"),
            "atol": tolerances.get("atol"), "repeats": repeats}


def _variant(robot, shear_factor=1.0, poissons_ratio=None):
    tubes = []
    for t in robot.tubes:
        rigidity = (t.torsional_rigidity * shear_factor if poissons_ratio is None
                    else t.flexural_rigidity / (1.0 + poissons_ratio))
        tubes.append(type(t)(t.length, t.straight_length, t.flexural_rigidity, rigidity,
                             t.radius_base, t.radius_tip, t.outer_diameter, t.inner_diameter,
                             t.name))
    return SpatialRobot(tuple(tubes), robot.name)


def _matched_step_angle(robot, reference, accuracy):
    """Coarsest RK4 step angle whose tip error on the pyctr case stays below ``accuracy``."""
    chosen, chosen_error = None, None
    for angle in MATCH_STEP_ANGLES:
        tip = solve_ctr3d(robot, *PLANAR_CASE, step_angle=angle).tip_position
        error = float(np.max(np.abs(tip - reference)))
        if error > accuracy:
            break
        chosen, chosen_error = angle, error
    if chosen is None:
        raise RuntimeError("ctr3d did not reach pyctr's accuracy")
    return chosen, chosen_error


def compare_pyctr(checkout, quick=False) -> dict:
    """Speed and tip differences against pyctr (see the module docstring)."""
    python = pyctr_python(checkout)
    robot = load_robot(ROBOT)
    inner = SpatialRobot((_variant(robot, poissons_ratio=0.0).tubes[0],), "inner, nu = 0")
    rigid = _variant(robot, shear_factor=RIGID_SHEAR_FACTOR)
    zero = [0.0] * 6
    cases = {"planar": (robot, PLANAR_CASE[0], PLANAR_CASE[2]),
             "single_nu0": (inner, [0.0], SPATIAL_WRENCH),
             "rigid": (rigid, TORSION_ALPHA, zero),
             "torsion": (robot, TORSION_ALPHA, zero)}
    results = {}
    for name, (model, alpha, wrench) in cases.items():
        ours = solve_ctr3d(model, alpha, [0.0] * len(alpha), wrench, steps=FINE_STEPS)
        runs = [_pyctr_case(ours, alpha, wrench, {}, 2 if quick else 5)]
        if name != "torsion":
            runs.append(_pyctr_case(ours, alpha, wrench, TIGHT))
        answers = _run_pyctr(python, model, runs)
        results[name] = {"ours": ours, "pyctr": answers}
    planar = results["planar"]

    def difference(name, run):
        return float(np.max(np.abs(np.array(results[name]["pyctr"][run]["tip"])
                                   - results[name]["ours"].tip_position)))

    pyctr_cpu, pyctr_error = planar["pyctr"][0]["cpu_s"], difference("planar", 0)
    default_cpu = best_cpu_time(lambda: solve_ctr3d(robot, *PLANAR_CASE), 200)
    angle, error = _matched_step_angle(robot, planar["ours"].tip_position, pyctr_error)
    matched_cpu = best_cpu_time(lambda: solve_ctr3d(robot, *PLANAR_CASE, step_angle=angle), 200)
    return {"ctr3d_pyctr_solve_s": planar["pyctr"][0]["time_s"],
            "ctr3d_pyctr_solve_cpu_s": pyctr_cpu,
            "ctr3d_pyctr_case_solve_cpu_s": matched_cpu,
            "ctr3d_pyctr_case_step_angle": angle,
            "ctr3d_pyctr_case_tip_error_m": error,
            "ctr3d_speedup_vs_pyctr": pyctr_cpu / matched_cpu,
            "ctr3d_speedup_vs_pyctr_default_steps": pyctr_cpu / default_cpu,
            "ctr3d_pyctr_tip_difference_m": pyctr_error,
            "ctr3d_pyctr_tip_difference_tight_m": max(
                difference(name, 1) for name in ("planar", "single_nu0", "rigid")),
            **{f"ctr3d_pyctr_tip_difference_tight_{name}_m": difference(name, 1)
               for name in ("planar", "single_nu0", "rigid")},
            "ctr3d_pyctr_torsion_difference_m": difference("torsion", 0)}


def run(quick: bool = False, pyctr_dir=None) -> dict:
    """ctr3d timings and ratios; with a pyctr checkout also the comparison with pyctr."""
    robot = load_robot(ROBOT)
    alpha, beta, wrench = SPATIAL_CASE
    reference = solve_ctr3d(robot, alpha, beta, wrench, steps=FINE_STEPS).tip_position
    solution = solve_ctr3d(robot, alpha, beta, wrench)
    solve_time = best_time(lambda: solve_ctr3d(robot, alpha, beta, wrench), 200 if quick else 1000)
    warm_time = best_time(lambda: solve_ctr3d(robot, alpha, beta, wrench, stability=False,
                                              guess=solution.unknowns), 200 if quick else 1000)
    bvp_time, bvp_tol = _calibrated_bvp(robot, SPATIAL_CASE, reference, quick)
    result = {"ctr3d_solve_s": solve_time, "ctr3d_solve_warm_s": warm_time,
              "ctr3d_tip_error_m": float(np.max(np.abs(solution.tip_position - reference))),
              "ctr3d_solve_bvp_s": bvp_time, "ctr3d_solve_bvp_tol": bvp_tol,
              "ctr3d_speedup_vs_solve_bvp": bvp_time / solve_time}
    pyctr_dir = pyctr_dir or os.environ.get("CTR_PYCTR_DIR")
    if pyctr_dir:
        result.update(compare_pyctr(Path(pyctr_dir), quick))
    return result


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv, pyctr_dir=os.environ.get("CTR_PYCTR_DIR")),
                     indent=1))
