"""Real-time scheduling of the nodes (ctr_graph.runtime): a node is built at normal scheduling
and every thread of its process runs at SCHED_FIFO once it spins."""
import json
import os
import subprocess
import sys

import pytest

from ctr_graph import runtime

#: A process with a second thread that moves to SCHED_FIFO 3 (every thread, or the caller only:
#: argv[1]) and prints which of its threads run at SCHED_FIFO.
THREADS = """
import json, os, sys, threading
from ctr_graph import runtime
stop = threading.Event()
helper = threading.Thread(target=stop.wait)
helper.start()
runtime.set_realtime_priority(3, every_thread=sys.argv[1] == "every")
main = threading.get_native_id()
print(json.dumps({"main" if int(t) == main else t: os.sched_getscheduler(int(t)) == os.SCHED_FIFO
                  for t in os.listdir("/proc/self/task")}))
stop.set()
"""

#: run_node with a node that notes its scheduling while it is built and, once spinning, that
#: of every thread of the process.
NODE = """
import json, os, sys
from rclpy.node import Node
from ctr_graph import runtime
seen = {}
def fifo(thread):
    return os.sched_getscheduler(thread) == os.SCHED_FIFO
class Probe(Node):
    def __init__(self):
        super().__init__("realtime_probe")
        seen["built_fifo"] = fifo(0)
        self.done = False
        self.create_timer(0.05, self.look)
    def look(self):
        threads = [int(t) for t in os.listdir("/proc/self/task")]
        seen["threads"], seen["spinning_fifo"] = len(threads), all(map(fifo, threads))
        self.done = True
    def close(self):
        self.destroy_node()
code = runtime.run_node(Probe)
print(json.dumps(seen))
sys.exit(code)
"""


pytestmark = pytest.mark.skipif(not runtime.realtime_priority_allowed(1),
                                reason="this system refuses SCHED_FIFO")


@pytest.mark.parametrize("which", ["every", "caller"])
def test_every_thread_of_the_process_moves_to_sched_fifo(which):
    run = subprocess.run([sys.executable, "-c", THREADS, which], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr
    fifo = json.loads(run.stdout)
    assert fifo.pop("main") and len(fifo) >= 1
    assert all(fifo.values()) if which == "every" else not any(fifo.values())


@pytest.mark.ros
def test_a_node_is_built_at_normal_scheduling_then_spins_at_sched_fifo():
    """The build's CPU time (imports, models, kernels) stays out of the kernel's real-time
    budget of its CPU; the middleware's threads, started during the build, follow."""
    run = subprocess.run([sys.executable, "-c", NODE], capture_output=True, text=True,
                         timeout=60, env=dict(os.environ, CTR_RT_PRIORITY="3"))
    assert run.returncode == 0, run.stderr
    seen = json.loads(run.stdout.strip().splitlines()[-1])
    assert seen == {"built_fifo": False, "threads": seen["threads"], "spinning_fifo": True}
    assert seen["threads"] > 2
