"""The child processes of a launch: started in a session of their own, logs prefixed, stopped
in escalating steps."""
from __future__ import annotations

import ctypes
import ctypes.util
import signal
import subprocess
import sys
import threading

PR_SET_PDEATHSIG = 1   # prctl(2): the signal a process gets when its parent dies


def end_with_parent():
    """In the child, before exec: SIGTERM when the launcher dies, even by SIGKILL (Linux), so no
    node or recorder outlives it (a recorder then closes its bag). The launcher starts children
    from its main thread, whose end is the process's end."""
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)

STOP_TIMEOUT = 5.0       # s for a node to exit after SIGINT before SIGTERM / SIGKILL


# ------------------------------------------------------------------------------ processes
class Output:
    """Serialised log lines on stderr, each prefixed with the process it came from."""

    def __init__(self):
        self.lock = threading.Lock()

    def line(self, who, text):
        with self.lock:
            print(f"[{who}] {text}", file=sys.stderr, flush=True)

    def forward(self, who, stream):
        def pump():
            for raw in iter(stream.readline, b""):
                self.line(who, raw.decode(errors="replace").rstrip())
            stream.close()
        thread = threading.Thread(target=pump, daemon=True, name=f"log-{who}")
        thread.start()
        return thread


class Process:
    """One child process of the launch (a node or the recorder)."""

    def __init__(self, name, argv, env, output):
        self.name, self.argv, self.env, self.output = name, argv, env, output
        self.popen = None
        self.restarts = 0
        self.stopping = False
        self.log_thread = None

    def start(self, argv=None):
        self.stopping = False
        self.popen = subprocess.Popen(argv or self.argv, env=self.env, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      start_new_session=True,  # Ctrl-C reaches the launcher only
                                      preexec_fn=end_with_parent)
        self.log_thread = self.output.forward(self.name, self.popen.stdout)

    def poll(self):
        return None if self.popen is None else self.popen.poll()

    def stop(self, timeout=STOP_TIMEOUT):
        """SIGINT, then SIGTERM, then SIGKILL; returns the exit code."""
        self.stopping = True
        if self.popen is None:
            return None
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0),
                          (signal.SIGKILL, 5.0)):
            if self.popen.poll() is not None:
                break
            try:
                self.popen.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                self.popen.wait(wait)
            except subprocess.TimeoutExpired:
                if sig != signal.SIGKILL:
                    self.output.line("launch", f"{self.name} did not stop on {sig.name}")
        if self.log_thread is not None:
            self.log_thread.join(2.0)
        return self.popen.returncode
