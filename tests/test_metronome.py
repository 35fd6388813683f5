"""ctr_graph.metronome.Metronome: absolute deadlines, and a spinning wait that changes CPU."""
import math
import os
import threading
import time

import pytest

from ctr_graph.metronome import NO_PASSES, Metronome, SlackQueue, run_now
from ctr_graph.runtime import LatencyHistogram

PERIOD = 1e-3
CPUS = sorted(os.sched_getaffinity(0))


def _run(calls, wait, idle=None, lock=None):
    """(metronome, start, [(perf_counter, affinity, overruns)] of its first ``calls`` calls)."""
    seen, done, made = [], threading.Event(), []

    def tick():
        seen.append((time.perf_counter(), os.sched_getaffinity(0), made[0].overruns))
        if len(seen) == calls:
            done.set()

    start = time.perf_counter()
    lock = lock or threading.Lock()
    with lock:      # no call before the metronome is known here
        made.append(Metronome(PERIOD, tick, lock, start, wait, idle))
    assert done.wait(10.0), f"{len(seen)} of {calls} calls in 10 s"
    made[0].stop()
    return made[0], start, seen[:calls]


@pytest.mark.parametrize("wait", ["sleep", "spin"])
def test_no_call_comes_before_its_deadline(wait):
    metronome, start, seen = _run(50, wait)
    assert not metronome.thread.is_alive()
    for k, (called, _, skipped) in enumerate(seen):   # a late call skips whole periods
        deadline = start + (k + 1 + skipped) * PERIOD
        assert called >= deadline, (k, called - deadline)


@pytest.mark.parametrize("wait", ["sleep", "spin"])
def test_the_clock_starts_once_its_thread_runs(wait):
    """A start 50 periods ago (a thread that took that long to come up) is no missed cycle:
    the first call comes START_LEAD after the thread runs where it will, and the idle work
    runs once before it, toward its deadline (it warms the CPU)."""
    seen, idled, done, lock = [], [], threading.Event(), threading.Lock()

    def tick():
        seen.append((time.perf_counter(), clock.overruns))
        if len(seen) == 5:
            done.set()

    with lock:
        made = time.perf_counter()
        clock = Metronome(PERIOD, tick, lock, made - 50 * PERIOD, wait,
                          idle=lambda deadline: idled.append((len(seen), deadline)))
    assert done.wait(10.0)
    clock.stop()
    assert seen[0][0] >= made + Metronome.START_LEAD and seen[0][1] == 0
    (calls_before, first_deadline), (calls_after, _) = idled[:2]
    assert (calls_before, calls_after) == (0, 1)
    assert made + 0.5 * Metronome.START_LEAD <= first_deadline
    assert first_deadline + 0.5 * Metronome.START_LEAD <= seen[0][0]


@pytest.mark.skipif(len(CPUS) < 2, reason="one CPU: a spinning metronome sleeps")
def test_a_spinning_metronome_takes_each_allowed_cpu_in_turn(monkeypatch):
    monkeypatch.setattr(Metronome, "SPIN_CPU_PERIOD", 5 * PERIOD)
    metronome, _, seen = _run(5 * 2 * len(CPUS), "spin")
    assert metronome.wait == "spin"
    on = [affinity for _, affinity, _ in seen]
    assert all(len(cpus) == 1 for cpus in on), on
    turns = [on[k] for k in range(0, len(on), 5)]
    assert all(on[k] == turns[k // 5] for k in range(len(on))), on   # 5 calls on each CPU
    assert [next(iter(cpus)) for cpus in turns] == CPUS * 2
    assert os.sched_getaffinity(0) == set(CPUS)     # the caller's own affinity is untouched


@pytest.mark.skipif(len(CPUS) < 2, reason="needs a second CPU to leave out")
def test_with_one_cpu_allowed_it_sleeps():
    os.sched_setaffinity(0, {CPUS[0]})
    try:
        metronome, _, seen = _run(5, "spin")
    finally:
        os.sched_setaffinity(0, set(CPUS))
    assert metronome.wait == "sleep"
    assert all(affinity == {CPUS[0]} for _, affinity, _ in seen)


def test_an_unknown_wait_is_refused_by_name():
    with pytest.raises(ValueError, match=r"wait: expected one of sleep, spin, got 'poll'"):
        Metronome(PERIOD, lambda: None, threading.Lock(), time.perf_counter(), "poll")


@pytest.mark.parametrize("wait", ["sleep", "spin"])
def test_idle_work_follows_each_call_holding_the_lock_with_the_next_deadline(wait):
    idled, lock = [], threading.Lock()
    _, start, seen = _run(40, wait, lambda deadline: idled.append(
        (time.perf_counter(), lock.locked(), deadline)), lock)
    calls = [called for called, _, _ in seen]
    assert len(idled) >= len(calls) + 1 and all(held for _, held, _ in idled)
    leading, _, early = idled[0]        # once before the first call, toward half its lead
    first = early + 0.5 * Metronome.START_LEAD          # the first call's deadline
    assert start + PERIOD <= first <= calls[0] and leading < calls[0]
    for k, (called, _, skipped) in enumerate(seen):     # after call k, before call k + 1
        idle_time, _, deadline = idled[k + 1]
        assert called < idle_time and (k + 1 == len(calls) or idle_time < calls[k + 1])
        assert deadline == pytest.approx(first + (k + 1 + skipped) * PERIOD, abs=1e-9)


def test_the_slack_queue_runs_its_calls_in_order_by_a_deadline_and_stays_bounded():
    ran = []
    queue = SlackQueue(limit=3)
    for k in range(5):
        queue.add(ran.append, k)
    assert ran == [0, 1] and len(queue.calls) == 3        # over the limit: the oldest ran
    queue.drain(until=time.perf_counter() - 1.0)            # no time left: nothing runs
    assert ran == [0, 1]
    queue.drain(most=2)
    assert ran == [0, 1, 2, 3]
    queue.add(lambda **kw: ran.append(kw), value=5)
    queue.drain()
    assert ran == [0, 1, 2, 3, 4, {"value": 5}] and not queue.calls
    run_now(ran.append, 6)
    assert ran[-1] == 6


def test_it_counts_its_calls_and_their_time():
    work = 2e-4
    calls, lock = [], threading.Lock()

    def tick():
        time.sleep(work)
        calls.append(1)

    clock = Metronome(PERIOD, tick, lock, time.perf_counter())
    deadline = time.perf_counter() + 10.0
    while len(calls) < 20 and time.perf_counter() < deadline:
        time.sleep(1e-3)
    clock.stop()
    assert clock.calls == len(calls) >= 20
    assert work <= clock.mean_call < 10.0 and clock.busy == pytest.approx(
        clock.mean_call * clock.calls)
    unstarted = Metronome(PERIOD, lambda: None, lock, time.perf_counter() + 60.0)
    assert unstarted.mean_call is None and unstarted.calls == 0
    unstarted.stop(timeout=0.0)     # it wakes in 60 s, finds itself stopped and ends


def test_its_statistics_tell_the_passes_longer_than_a_period():
    """Every 5th call works 1.5 periods, the others 0.1 of one (on the clock, not asleep)."""
    calls, lock = [], threading.Lock()

    def tick():
        work = 1.5 * PERIOD if len(calls) % 5 == 4 else 0.1 * PERIOD
        until = time.perf_counter() + work
        while time.perf_counter() < until:
            pass
        calls.append(work)

    clock = Metronome(PERIOD, tick, lock, time.perf_counter())
    deadline = time.perf_counter() + 10.0
    while len(calls) < 50 and time.perf_counter() < deadline:
        time.sleep(1e-3)
    clock.stop()
    figures, long_calls = clock.statistics(), calls.count(1.5 * PERIOD)
    assert long_calls >= 10 and set(figures) == set(NO_PASSES)
    # a call preempted for a period counts too: at least the long ones, and not the most
    assert long_calls <= figures["passes_over_period"] < 0.5 * clock.calls
    assert 0.1 * PERIOD <= figures["pass_p50"] < PERIOD <= 1.5 * PERIOD <= figures["pass_max"]
    assert figures["pass_p99"] >= 1.5 * PERIOD - LatencyHistogram.BIN
    assert figures["pass_mean"] == pytest.approx(clock.busy / clock.calls)
    unstarted = Metronome(PERIOD, lambda: None, lock, time.perf_counter() + 60.0)
    assert unstarted.statistics() == dict(NO_PASSES, passes_over_period=0, missed_waiting=0,
                                          missed_in_slack=0, missed_stalled=0, overruns=[])
    unstarted.stop(timeout=0.0)


def test_a_periodic_call_in_the_slack_is_queued_when_due_and_skips_the_periods_it_missed():
    ran = []
    queue = SlackQueue()
    queue.every(0.02, lambda: ran.append("timer"))
    queue.add(ran.append, 0)
    queue.drain()
    assert ran == [0]                   # not due yet
    time.sleep(0.025)
    queue.add(ran.append, 1)
    queue.drain()
    assert ran == [0, 1, "timer"]       # due: queued after what waited
    time.sleep(0.07)                    # three and a half periods
    queue.drain()
    assert ran == [0, 1, "timer", "timer"]      # once, not caught up
    (due, period, _), = queue.periodic
    assert time.perf_counter() < due <= time.perf_counter() + period


def test_cycles_missed_while_the_clock_waited_are_told_from_those_behind_long_calls():
    """A clock whose thread cannot run on time (here its lock is held for five periods) misses
    cycles while it waits: ``missed_waiting`` counts them. Cycles missed behind calls that ran
    longer than the period are not among them, nor among ``missed_in_slack``, which counts
    those behind idle work that ran past the deadline."""
    lock = threading.Lock()
    waiting = Metronome(PERIOD, lambda: None, lock, time.perf_counter())
    time.sleep(20 * PERIOD)
    with lock:
        time.sleep(5 * PERIOD)
    time.sleep(20 * PERIOD)
    waiting.stop()
    assert waiting.overruns >= 3
    assert waiting.statistics()["missed_waiting"] == waiting.overruns
    long_calls = Metronome(PERIOD, lambda: time.sleep(3.5 * PERIOD), threading.Lock(),
                           time.perf_counter())
    time.sleep(40 * PERIOD)
    long_calls.stop()
    figures = long_calls.statistics()
    assert long_calls.overruns >= 5
    assert figures["missed_waiting"] == figures["missed_in_slack"] == 0
    long_idle = Metronome(PERIOD, lambda: None, threading.Lock(), time.perf_counter(),
                          idle=lambda deadline: time.sleep(3.5 * PERIOD))
    time.sleep(40 * PERIOD)
    long_idle.stop()
    figures = long_idle.statistics()
    assert long_idle.overruns >= 5 and figures["missed_in_slack"] == long_idle.overruns
    assert figures["missed_waiting"] == 0


def test_cycles_lost_while_the_thread_was_off_its_cpu_unswitched_are_told_as_stalled():
    """A cycle missed while the thread blocked (a lock held by another thread, a sleep in the
    call) or ran (a call that spins too long) is not stalled: only time off the CPU without a
    context switch is (the host, interrupts). Real clocks for the first; readings made up for
    the last, as no user-space program can stop its own virtual CPU."""
    lock = threading.Lock()
    blocked = Metronome(PERIOD, lambda: None, lock, time.perf_counter(), "spin")
    time.sleep(20 * PERIOD)
    with lock:
        time.sleep(5 * PERIOD)
    time.sleep(20 * PERIOD)
    blocked.stop()
    log = blocked.statistics()["overruns"]
    assert blocked.overruns >= 3 and sum(entry["cycles"] for entry in log) == blocked.overruns
    waited = [entry for entry in log if entry["blocked"] >= 1]
    assert waited and max(entry["off_cpu_s"] for entry in waited) >= 3 * PERIOD
    # none of the cycles lost waiting for the lock is stalled; only a host stop elsewhere can be
    assert all(entry["stalled_cycles"] == 0 for entry in waited)
    assert blocked.missed_stalled == sum(entry["stalled_cycles"] for entry in log)
    for wait in Metronome.WAITS:
        def spin_long():
            until = time.perf_counter() + 3.5 * PERIOD
            while time.perf_counter() < until:
                pass
        spinning = Metronome(PERIOD, spin_long, threading.Lock(), time.perf_counter(), wait)
        time.sleep(30 * PERIOD)
        spinning.stop()
        log = spinning.overrun_log
        assert spinning.overruns >= 5, wait
        # the call's own spinning is never stalled; time the host stops the thread meanwhile
        # is (here it stops one for 1-10 ms a few times a minute, more often when loaded)
        assert all(entry["stalled_cycles"] <= math.ceil(entry["off_cpu_s"] / PERIOD)
                   for entry in log), (wait, log)
        assert any(entry["cycles"] >= 2 and entry["stalled_cycles"] == 0 for entry in log), \
            (wait, log)
    made = Metronome(PERIOD, lambda: None, threading.Lock(), time.perf_counter() + 60.0)
    made.stop(timeout=0.0)
    made._deadline = 1.0                       # due at 1 s; the call starts at 1.0035 s
    last = (0.999, 10.0, 7, 3, 0, 0.0, 0)      # the last call's start: s, CPU s, switches...

    def count(mark):    # an overrun of 3 cycles after a call and an idle of no time
        made._count_stall(3, last, mark, 0.0, 0.0)

    count((1.0035, 10.0015, 7, 3, 0, 0.0, 0))      # 3 ms off, unswitched
    assert made.missed_stalled == 3             # on time but for those 3 ms
    count((1.0035, 10.0033, 7, 3, 0, 0.0, 0))      # 1.2 ms off
    assert made.missed_stalled == 3 + 1         # two cycles late even without them
    count((1.0035, 10.0015, 8, 3, 0, 0.0, 0))      # it blocked once
    count((1.0035, 10.0015, 7, 4, 0, 0.0, 0))      # it was switched out
    count((1.0035, 10.0008, 8, 3, 1, 0.0025, 0))   # its own sleep, 2.5 ms
    assert made.missed_stalled == 5             # and 1.2 ms off besides
    assert [entry["stalled_cycles"] for entry in made.overrun_log] == [3, 1, 0, 0, 1]
