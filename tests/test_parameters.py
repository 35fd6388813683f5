"""Run-time parameters: ctr_graph.runtime.declare (applied live, or refused with the reason) and
the controller's bumpless gain changes (ctr_controller.retune)."""
import dataclasses

import numpy as np
import pytest
from rclpy.parameter import Parameter

from ctr_controller.laws import ARCHITECTURES, Gains, IndirectHybridLaw, TaskInputs
from ctr_controller.retune import retune
from ctr_graph import runtime
from ctr_sim.validate import InputError


def test_live_parameter_applied_fixed_one_refused_with_the_reason(make_node):
    node = make_node("params_under_test")
    applied = []
    gain = runtime.declare(node, "gain", 2.0, "a gain", low=0.0, high=10.0,
                           on_change=applied.append)
    rate = runtime.declare(node, "rate", 1000.0, "tick rate", low=1.0, high=1e4, unit="Hz")
    assert (gain, rate) == (2.0, 1000.0)
    result, = node.set_parameters([Parameter("gain", value=3.5)])
    assert result.successful and applied == [3.5]
    assert node.get_parameter("gain").value == 3.5
    result, = node.set_parameters([Parameter("rate", value=500.0)])
    assert not result.successful
    assert "rate: fixed while the node runs" in result.reason and "tick period" in result.reason
    assert node.get_parameter("rate").value == 1000.0
    result, = node.set_parameters([Parameter("gain", value=11.0)])   # outside its range
    assert not result.successful and applied == [3.5]
    descriptor, = node.describe_parameters(["rate"])
    assert "fixed while the node runs" in descriptor.additional_constraints
    assert "[1.0, 10000.0] Hz" in descriptor.description


def test_on_change_may_refuse_and_arrays_are_checked_per_element(make_node):
    node = make_node("params_refusing")

    def refuse_above_one(value):
        if value > 1.0:
            raise InputError(f"parameter force: expected <= 1.0, got {value!r}")

    runtime.declare(node, "force", 0.5, "force", low=0.0, high=5.0, on_change=refuse_above_one)
    runtime.declare(node, "limits", [0.0, 1.0], "limits", low=0.0, high=2.0, length=2,
                    on_change=lambda value: None)
    result, = node.set_parameters([Parameter("force", value=2.0)])
    assert not result.successful and "expected <= 1.0" in result.reason
    assert node.get_parameter("force").value == 0.5
    result, = node.set_parameters([Parameter("limits", value=[0.0, 3.0])])
    assert not result.successful and "parameter limits" in result.reason
    result, = node.set_parameters([Parameter("limits", value=[0.5, 1.5])])
    assert result.successful


def _law_output(law, force_x, position_y):
    inputs = TaskInputs(force=np.array([force_x, 0.0]), position=np.array([0.029, position_y]),
                        desired_force=3e-3, desired_force_rate=0.0, desired_position=1e-4,
                        desired_velocity=0.0, normal_reference=0.029,
                        compliance=np.array([[0.3, 0.01], [0.01, 0.05]]), dt=1e-3)
    return law.command(inputs).velocity


@pytest.mark.parametrize("changes", [{"force_ki": 900.0}, {"force_kp": 40.0},
                                     {"force_kp": 250.0, "force_ki": 6000.0},
                                     {"position_ki": 400.0}])
def test_retune_is_bumpless(changes):
    """The command for the last tick's errors is the same before and after the change, and a
    plain gain change (no retune) would have stepped it."""
    law = IndirectHybridLaw(Gains(100.0, 2500.0, 100.0, 2500.0), ARCHITECTURES["hybrid"])
    for _ in range(50):       # build up integrals and a last error
        _law_output(law, 2e-3, 0.0)
        law.commit(1e-3)
    force_x = 3e-3 - law.previous_force_error[0]     # the last tick's force again
    before = _law_output(law, force_x, 0.0)
    naive = dataclasses.replace(law, gains=dataclasses.replace(law.gains, **changes))
    stepped = _law_output(naive, force_x, 0.0)
    retune(law, **changes)
    after = _law_output(law, force_x, 0.0)
    assert np.abs(stepped - before).max() > 1e-6
    np.testing.assert_allclose(after, before, rtol=1e-12, atol=1e-15)
    assert all(getattr(law.gains, k) == v for k, v in changes.items())


def test_retune_refuses_what_it_cannot_keep_continuous():
    law = IndirectHybridLaw(Gains(100.0, 2500.0, 100.0, 2500.0), ARCHITECTURES["hybrid"])
    law.force_integral = (1e-5, 0.0)
    with pytest.raises(InputError, match="force_ki"):
        retune(law, force_ki=0.0)
    with pytest.raises(InputError, match="gains: expected one of"):
        retune(law, stiffness=1.0)
    with pytest.raises(InputError, match="gains.force_kp"):
        retune(law, force_kp=-1.0)
    assert law.gains.force_ki == 2500.0
