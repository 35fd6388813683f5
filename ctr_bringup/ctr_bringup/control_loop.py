"""The loop composed in one process: simulator, estimator and controller, one real-time pass.

See ``ctr_bringup.composed`` (``loop``). ``ctr_control_loop --ros-args --params-file
simulator.yaml --params-file estimator.yaml --params-file controller.yaml`` (``ctr launch
--compose loop`` starts it so).
"""
from __future__ import annotations

import os

from ctr_graph import runtime
from ctr_graph.errors import GraphInputError

from .composed import Composition, Tee, both


class ControlLoop(Composition):
    """A :class:`SimulatorNode`, an :class:`EstimatorNode` and a :class:`ControllerNode` wired
    into one real-time pass per tick.

    The simulator's metronome thread runs the pass holding the simulator's lock. The other
    callbacks (references, services, parameters, timers) run on the executor thread; the
    estimator's and the controller's are wrapped to take the same lock, as the simulator's own
    that touch the plant do, so no callback sees a node in the middle of a tick.
    """

    NODE_NAME = "simulator+estimator+controller"

    def __init__(self, **kwargs):
        from ctr_controller.controller_node import ControllerNode
        from ctr_estimator.estimator_node import EstimatorNode
        from ctr_sim.simulator_node import SimulatorNode

        simulator = SimulatorNode(subscribe_inputs=False, **kwargs)
        if simulator.mode != "realtime":
            simulator.destroy_node()
            raise GraphInputError(
                "mode: the composed loop runs in real time only (lockstep: --compose sensing "
                "or separate nodes)")
        rest = dict({k: v for k, v in kwargs.items() if k != "context"},
                    context=simulator.context, subscribe_inputs=False)
        estimator = EstimatorNode(**rest)
        controller = ControllerNode(**rest)
        super().__init__((simulator, estimator, controller))
        for node in (estimator, controller):
            for entity in (*node.subscriptions, *node.timers, *node.services):
                entity.callback = _locked(simulator.lock, entity.callback)
        # the controller first: a tick's joint reading must be there when its estimate arrives
        simulator.joint_pub = Tee(simulator.joint_pub,
                                  both(controller.on_joints, estimator.on_joints))
        simulator.pose_pub = Tee(simulator.pose_pub, estimator.on_pose)
        estimator.estimate_pub = Tee(estimator.estimate_pub, controller.on_estimate)
        controller.setpoint_pub = Tee(controller.setpoint_pub, simulator.on_setpoint)
        # between ticks: the tube shape, else a moving q3's next PRB model
        simulator.idle = lambda: simulator.publish_shape() or estimator.prefetch()


def _locked(lock, callback):
    def call(*args):
        with lock:
            return callback(*args)
    return call


#: The middleware sends the loop's messages from a thread of its own (Fast DDS asynchronous
#: publication), so a publish on the real-time thread only hands its message over.
PUBLICATION_MODE = ("RMW_FASTRTPS_PUBLICATION_MODE", "ASYNCHRONOUS")


def main(args=None):
    os.environ.setdefault(*PUBLICATION_MODE)   # before the middleware starts; a user's wins
    return runtime.run_node(ControlLoop, args)


if __name__ == "__main__":
    raise SystemExit(main())
