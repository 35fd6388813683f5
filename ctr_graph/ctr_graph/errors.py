"""The one error the ROS layer raises for bad input."""


class GraphInputError(ValueError):
    """A bad parameter, topic name, setting or message for the graph: the text names it.

    Like ``ctr_sim.validate.InputError`` (the numerics' own), it ends a command or a node with one
    line and exit code 2; kept here so that the ROS layer needs nothing of the packages above it.
    """
