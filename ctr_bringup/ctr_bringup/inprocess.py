"""The node graph in one process: the three nodes on any executor (tests, notebooks, composition).

The nodes get the same parameters as ``ctr launch`` gives them
(:func:`ctr_bringup.parameters.node_parameters`); only the processes differ. ::

    graph = InProcessGraph("case1-soft-a", "lockstep", duration=0.3, run_dir=tmp)
    graph.run(timeout=60)          # spins until the simulator has run its duration
    graph.close()
    summary = graph.summary()      # the ctr sim run summary of what the graph did
"""
import time
from pathlib import Path


def parameter_overrides(values):
    """rclpy Parameters from a {name: value} mapping (lists typed by their items)."""
    from rclpy.parameter import Parameter

    overrides = []
    for name, value in values.items():
        if isinstance(value, list) and not value:
            continue    # an empty array keeps the node's default
        overrides.append(Parameter(name, value=value))
    return overrides


class InProcessGraph:
    """Simulator, estimator and controller nodes of ``scenario`` in one rclpy context.

    Parameters
    ----------
    scenario : str or Scenario
    mode : {"realtime", "lockstep"}
    duration : float
        Simulated time to run, s.
    run_dir : path
        Where the parameter files' targets (tube, scenario) and the nodes' logs go.
    context : rclpy.context.Context, optional
        Default: a new one, initialised here and shut down by :meth:`close`.
    overrides : dict of str -> dict, optional
        Extra parameters per node name, e.g. ``{"controller": {"stale_timeout": 0.02}}``.
    """

    def __init__(self, scenario, mode, duration, run_dir, context=None, overrides=None):
        import rclpy
        from rclpy.context import Context

        from ctr_bringup.parameters import node_parameters
        from ctr_controller.controller_node import ControllerNode
        from ctr_controller.scenario import load_scenario
        from ctr_estimator.estimator_node import EstimatorNode
        from ctr_sim.simulator_node import SimulatorNode

        self.scenario = load_scenario(scenario)
        self.run_dir = Path(run_dir)
        self.own_context = context is None
        if context is None:
            context = Context()
            rclpy.init(context=context)
        self.context = context
        parameters = node_parameters(self.scenario, mode, duration, self.run_dir, False,
                                     monitored=False)
        for name, extra in (overrides or {}).items():
            parameters[name].update(extra)
        self.parameters = parameters
        classes = {"simulator": SimulatorNode, "estimator": EstimatorNode,
                   "controller": ControllerNode}
        self.nodes = {}
        for name in ("estimator", "controller", "simulator"):
            self.nodes[name] = classes[name](
                context=context, parameter_overrides=parameter_overrides(parameters[name]))

    @property
    def simulator(self):
        return self.nodes["simulator"]

    def executor(self):
        """A SingleThreadedExecutor with the three nodes."""
        from rclpy.executors import SingleThreadedExecutor

        executor = SingleThreadedExecutor(context=self.context)
        for node in self.nodes.values():
            executor.add_node(node)
        return executor

    def run(self, timeout, executor=None, until=None):
        """Spin until the simulator is done (or ``until()`` is true); False on ``timeout`` s."""
        executor = executor or self.executor()
        deadline = time.monotonic() + timeout
        try:
            while not (self.simulator.done or (until is not None and until())):
                if time.monotonic() > deadline:
                    return False
                executor.spin_once(timeout_sec=0.05)
            return True
        finally:
            executor.shutdown()

    def close(self):
        """Write the nodes' logs and statistics, destroy them (and the context if ours)."""
        for node in self.nodes.values():
            node.close()
        self.nodes = {}
        if self.own_context:
            self.context.try_shutdown()

    def summary(self):
        """The ``ctr sim run`` summary from the nodes' logs (after :meth:`close`)."""
        from ctr_bringup import evaluation

        run = evaluation.from_logs(self.parameters["simulator"]["truth_log"],
                                   [self.parameters["controller"]["status_log"]])
        return evaluation.summary(run, self.scenario, mode=self.parameters["simulator"]["mode"],
                                  duration=self.parameters["simulator"]["duration"])

