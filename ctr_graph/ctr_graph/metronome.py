"""The real-time clock of the simulator: calls on absolute wall-clock deadlines, on a thread,
and the calls that can wait for the slack after one (:class:`SlackQueue`)."""
import os
import resource
import sys
import threading
import time
from collections import deque

from .runtime import LatencyHistogram


class Metronome:
    """Calls ``tick()`` every ``period`` s on absolute wall-clock deadlines, on a thread.

    rclpy timers drift (the next call is due a period after the last one ran) and the
    EventsExecutor has no guard conditions, so a thread keeps the deadlines. A deadline missed by
    whole periods skips them (counted in ``overruns``) rather than catching up in a burst.
    ``lock`` is held around each call. The first call comes a period after ``start``, or
    :attr:`START_LEAD` after the thread runs on its CPU when that is later; ``idle`` runs once
    before it, toward half that lead before it.

    ``wait``: ``"sleep"`` until the deadline, or ``"spin"`` on the clock. On this machine (a
    virtual one) a thread whose CPU went idle or ran another thread between two calls runs the
    next call about twice as slowly (caches, and the host's wake-up); spinning keeps its CPU
    busy and warm. A thread that never leaves its CPU at SCHED_FIFO is stopped by the kernel for
    the rest of each second once it used ``/proc/sys/kernel/sched_rt_runtime_us`` of it (50 ms
    a second by default), so a spinning metronome moves to the next allowed CPU every
    :attr:`SPIN_CPU_PERIOD` s; with one CPU it sleeps.

    ``idle(deadline)``, when given, is called after each call, holding ``lock``: work that can
    wait, to be done before the next deadline (``time.perf_counter``) or left for a later period.

    Each call also reads the thread's CPU clock and context switches, so that a missed cycle can
    be told from what cost it: the wall time since the last call's start that the thread spent
    off its CPU (not in its own sleeps) without having blocked (no voluntary switch beyond its
    sleeps) nor been switched out (no involuntary one) was taken by the host (its hypervisor
    stopped the virtual CPU) or by the kernel's interrupts: none of the process's doing. The
    cycles that the call would not have missed without that time are ``missed_stalled``.
    """

    #: How it may wait for its next deadline.
    WAITS = ("sleep", "spin")
    #: Longest wait of the metronome for the GIL (``sys.setswitchinterval``), s.
    SWITCH_INTERVAL = 5e-4
    #: Least s between this thread running (on its CPU) and its first call: half of it for an
    #: ``idle()`` first, which warms this CPU (a first call straight after its move took ~1 ms),
    #: and half to spare (the first idle's calls are cold too: one that began just before its
    #: deadline ran 0.8 ms past it).
    START_LEAD = 5e-3
    #: s a spinning metronome stays on one CPU: half the kernel's real-time period (1 s); each
    #: move costs the next call ~0.5 ms (cold caches).
    SPIN_CPU_PERIOD = 0.5
    #: Overruns whose details :meth:`statistics` keeps (the first ones), for diagnosis.
    OVERRUNS_KEPT = 20

    def __init__(self, period: float, tick, lock, start: float, wait: str = "sleep",
                 idle=None):
        if wait not in self.WAITS:
            raise ValueError(f"wait: expected one of {', '.join(self.WAITS)}, got {wait!r}")
        self.period, self.tick, self.lock, self.idle = period, tick, lock, idle
        self.overruns = 0
        self.missed_waiting = 0     # of those, cycles missed while the clock waited on time
        self.missed_in_slack = 0    # and those the last idle() made the call miss
        self.missed_stalled = 0     # and those lost while the host or interrupts held the CPU
        self.overrun_log = []       # the first OVERRUNS_KEPT overruns: what each one cost
        self.sleeps, self.slept = 0, 0.0    # calls of time.sleep() and the s they asked for
        self.calls, self.busy = 0, 0.0      # calls of tick() and the s they took
        self.passes = LatencyHistogram()    # how long each call took
        self.stopped = False
        self._deadline = start + period
        self.cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        self.wait = wait if len(self.cpus) > 1 else "sleep"
        sys.setswitchinterval(self.SWITCH_INTERVAL)
        self.thread = threading.Thread(target=self._run, daemon=True, name="metronome")
        self.thread.start()

    def _run(self):
        wait = self._spin if self.wait == "spin" else self._sleep
        cpu_turn = max(1, int(round(self.SPIN_CPU_PERIOD / self.period)))
        if self.wait == "spin":
            self._take_cpu(cpu_turn)
        # the clock starts once this thread runs where it will: starting it and moving it took
        # up to ~1 ms here, and a first (cold) call that late missed a cycle
        self._deadline = max(self._deadline, time.perf_counter() + self.START_LEAD)
        took = idled = 0.0      # s the last call and the last idle() took
        if self.idle is not None:
            with self.lock:
                began = time.perf_counter()
                self.idle(self._deadline - 0.5 * self.START_LEAD)
                idled = time.perf_counter() - began
        last = self._mark(time.perf_counter())
        while not self.stopped:
            ready = time.perf_counter()
            wait()
            with self.lock:
                if self.stopped:
                    return
                started = time.perf_counter()
                mark = self._mark(started)
                late = int((started - self._deadline) / self.period)
                if late > 0:
                    self.overruns += late
                    if ready < self._deadline:  # not a long call: the thread did not run
                        self.missed_waiting += late
                    else:
                        self.missed_in_slack += late - self._late_without(started, idled)
                    self._count_stall(late, last, mark, took, idled)
                    self._deadline += late * self.period
                last = mark
                self.tick()
                ended = time.perf_counter()
                took = ended - started
                self.busy += took
                self.passes.add(took)
                self._deadline += self.period
                self.calls += 1
                if self.wait == "spin" and self.calls % cpu_turn == 0:
                    self._take_cpu(cpu_turn)    # before the idle work, which warms the new CPU
                if self.idle is not None:   # also after a last call that stopped it
                    self.idle(self._deadline)
                    idled = time.perf_counter() - ended

    def _mark(self, now):
        usage = resource.getrusage(resource.RUSAGE_THREAD)
        return (now, time.thread_time(), usage.ru_nvcsw, usage.ru_nivcsw, self.sleeps, self.slept,
                usage.ru_minflt + usage.ru_majflt)

    def _count_stall(self, late, last, mark, took, idled):
        """Count an overrun of ``late`` cycles in ``missed_stalled`` for the part of them the
        host or interrupts took; ``last`` and ``mark`` are :meth:`_mark` at the last call's
        start and at this one's, ``took`` and ``idled`` the s of the last call and idle()."""
        wall, cpu, voluntary, involuntary, sleeps, slept, page_faults = (
            now - then for now, then in zip(mark, last))
        off_cpu = max(0.0, wall - cpu - slept)
        blocked = max(0, voluntary - sleeps)
        stalled = off_cpu if blocked == 0 and involuntary == 0 else 0.0
        without = self._late_without(mark[0], stalled)
        self.missed_stalled += late - without
        if len(self.overrun_log) < self.OVERRUNS_KEPT:
            self.overrun_log.append({"call": self.calls, "cycles": late, "since_last_call_s": wall,
                                     "last_call_s": took, "last_idle_s": idled,
                                     "off_cpu_s": off_cpu, "blocked": blocked,
                                     "switched_out": involuntary, "page_faults": page_faults,
                                     "stalled_cycles": late - without})

    def _late_without(self, started, seconds):
        """Cycles a call that began at ``started`` would have missed ``seconds`` sooner."""
        return max(0, int((started - seconds - self._deadline) / self.period))

    def _take_cpu(self, cpu_turn):
        os.sched_setaffinity(0, {self.cpus[(self.calls // cpu_turn) % len(self.cpus)]})

    @property
    def mean_call(self):
        """Mean s of one ``tick()`` so far (None before the first)."""
        return self.busy / self.calls if self.calls else None

    def statistics(self) -> dict:
        """How long the calls of ``tick()`` took so far, in s: ``pass_mean``, ``pass_p50``,
        ``pass_p99``, ``pass_max`` (None before the first), and ``passes_over_period``, the
        calls longer than a period: a missed cycle (``overruns``) needs one, or a run of
        calls that together overran by a period, or a thread that did not run on time:
        ``missed_waiting`` counts the missed cycles whose wait began before its deadline
        (the kernel or the host stopped the thread, or another thread held ``lock``), and
        ``missed_in_slack`` those that the call would not have missed without the last
        ``idle()``; the rest came from the calls. ``missed_stalled`` counts those that the host or
        the kernel's interrupts took (see the class), whichever of those three they were, and
        ``overruns`` has the first :attr:`OVERRUNS_KEPT` overruns: the call, the cycles it
        missed, the s since the last call began, of which the last call, the last idle() and
        off the CPU, and how often it blocked, was switched out or faulted a page meanwhile."""
        passes = self.passes
        return {"pass_mean": self.mean_call,
                "pass_p50": passes.percentile(50), "pass_p99": passes.percentile(99),
                "pass_max": passes.max if passes.count else None,
                "passes_over_period": passes.count_over(self.period),
                "missed_waiting": self.missed_waiting, "missed_in_slack": self.missed_in_slack,
                "missed_stalled": self.missed_stalled, "overruns": list(self.overrun_log)}

    def _sleep(self):
        left = self._deadline - time.perf_counter()
        if left > 0.0:
            self.sleeps += 1
            self.slept += left
            time.sleep(left)

    def _spin(self):
        deadline, clock = self._deadline, time.perf_counter
        while clock() < deadline:
            pass

    def stop(self, timeout: float = 1.0) -> None:
        self.stopped = True
        self.thread.join(timeout)


#: :meth:`Metronome.statistics` where no metronome ran (lockstep, or before the clock started).
NO_PASSES = dict.fromkeys(("pass_mean", "pass_p50", "pass_p99", "pass_max", "passes_over_period",
                           "missed_waiting", "missed_in_slack", "missed_stalled", "overruns"))


def run_now(call, *args, **kwargs):
    """What a node does with a call that could wait for the slack, outside a composed loop."""
    call(*args, **kwargs)


class SlackQueue:
    """Calls that can wait for the slack after a tick: a composed loop's evaluation and tool
    outputs (``ctr_bringup.control_loop``). :meth:`add` queues one (a node's ``after_tick``),
    :meth:`every` a periodic one (a timer), :meth:`drain` runs them in order until a deadline.
    With more than ``limit`` waiting the oldest runs at once: a slow second delays them, it
    cannot grow the queue or drop one.
    """

    #: Calls that may wait: ~2 s of a loop's outputs (~5 a tick at 1 kHz), so a slow stretch of
    #: the host leaves them waiting instead of adding them to its passes.
    LIMIT = 10000

    def __init__(self, limit: int = LIMIT):
        self.calls, self.limit = deque(), int(limit)
        self.periodic = []      # [next due (time.perf_counter), period, call]

    def add(self, call, *args, **kwargs) -> None:
        self.calls.append((call, args, kwargs))
        if len(self.calls) > self.limit:
            self._run_oldest()

    def every(self, period: float, call) -> None:
        """Queue ``call()`` every ``period`` s from now on, as a timer would (a period the
        slack was too short for is skipped, not caught up)."""
        self.periodic.append([time.perf_counter() + period, float(period), call])

    def drain(self, until: float = float("inf"), most: int | None = None) -> None:
        """Run the waiting calls in order while ``time.perf_counter() < until`` (``most`` of
        them at most)."""
        clock = time.perf_counter
        now = clock()
        for timer in self.periodic:
            if timer[0] <= now:
                self.add(timer[2])
                timer[0] += (int((now - timer[0]) / timer[1]) + 1) * timer[1]
        left = len(self.calls) if most is None else most
        while self.calls and left > 0 and clock() < until:
            self._run_oldest()
            left -= 1

    def _run_oldest(self):
        call, args, kwargs = self.calls.popleft()
        call(*args, **kwargs)
