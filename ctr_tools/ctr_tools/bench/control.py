"""Controller benchmark (``scripts/bench``): one controller step and the closed-loop rate.

Figures (SI units):

* ``controller_step_s``: one :meth:`HybridController.step` including its own force estimate
  (proposed PRB, 30 DoF), the control law and the robot Jacobian, in contact on case1-soft-a;
* ``controller_law_s``: the same step with the estimate precomputed (law + Jacobian + safety);
* ``controller_estimate_s``: the estimate alone (the baseline the step is measured against);
* ``controller_step_continuum_s``: the step with the continuum-inverse estimator;
* ``closed_loop_steps_per_s``: ticks per second of ``ctr sim run`` (plant solve included) on
  case1-soft-a; ``closed_loop_case2_steps_per_s`` the same on case2-soft, where q3 moves every
  tick (the estimator and the plant then rebuild their per-length data each tick);
* ``plant_step_s``: one plant tick (servo + contact BVP + tracker), the loop's other half.

The step figures are ratios-ready: the estimate and the plant tick are measured in the same
process as the step, so ``controller_law_s / controller_estimate_s`` is meaningful anywhere.
"""
import copy
import time

from ctr_controller.closed_loop import run_scenario
from ctr_controller.scenario import load_scenario
from ctr_tools.bench.mechanics import best_time

SCENARIO = "case1-soft-a"


def _in_contact(scenario, method=None, settle=0.5):
    """Plant and controller run to ``settle`` s, so the step is timed in contact."""
    plant = scenario.make_plant()
    controller = scenario.make_controller(scenario.make_estimator(method))
    state = plant.state
    for _ in range(int(settle * scenario.rate)):
        step = controller.step(state.time, state.joints, state.tracked_tip,
                               tracked_time=state.tracked_time)
        state = plant.step(step.setpoint)
    return plant, controller, state


def _step_time(controller, state, repeats, estimate=None):
    """Time of a step from the same saved controller state (the copy is outside the timing)."""
    saved = copy.deepcopy(controller.__dict__)

    def one():
        controller.step(state.time + 1.0 / 1000.0, state.joints, state.tracked_tip,
                        estimate=estimate, tracked_time=state.tracked_time)

    best = float("inf")
    for _ in range(5):
        elapsed = 0.0
        for _ in range(repeats):
            controller.__dict__.update(copy.deepcopy(saved))
            start = time.perf_counter()
            one()
            elapsed += time.perf_counter() - start
        best = min(best, elapsed / repeats)
    controller.__dict__.update(saved)
    return best


def run(quick=False):
    scenario = load_scenario(SCENARIO)
    scenario.prb_model()
    repeats = 100 if quick else 1000
    plant, controller, state = _in_contact(scenario)
    estimate = controller.estimate(controller.last_step.tip_base, state.joints[2])
    figures = {
        "controller_estimate_s": best_time(
            lambda: controller.estimator.estimate(controller.last_step.tip_base,
                                                  state.joints[2], warm_start=estimate),
            repeats),
        "controller_step_s": _step_time(controller, state, repeats),
        "controller_law_s": _step_time(controller, state, repeats, estimate=estimate),
        "plant_step_s": best_time(lambda: plant._solve(state.time, state.joints, state),
                                  repeats),
    }
    _, continuum, continuum_state = _in_contact(scenario, "continuum")
    figures["controller_step_continuum_s"] = _step_time(continuum, continuum_state,
                                                        repeats // 2)
    duration = 0.5 if quick else 3.0
    result = run_scenario(scenario, duration=duration)
    figures["closed_loop_steps_per_s"] = result.summary["steps_per_s"]
    figures["closed_loop_continuum_steps_per_s"] = run_scenario(
        scenario, duration=duration, estimator_method="continuum").summary["steps_per_s"]
    figures["closed_loop_case2_steps_per_s"] = run_scenario(
        "case2-soft", duration=duration).summary["steps_per_s"]
    return figures
