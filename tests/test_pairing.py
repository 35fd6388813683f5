"""ctr_graph.pairing: the loop's inputs paired by tick, never by "latest"."""
from ctr_graph.pairing import TickPairing

MS = 1_000_000


def test_each_tick_gets_its_own_estimate_once():
    pairing = TickPairing(latency=0.0)
    pairing.add_joints(1 * MS, "q1")
    pairing.add_estimate(1 * MS, "e1")
    assert pairing.match() == (1 * MS, "q1", 1 * MS, "e1")
    assert pairing.match() is None                      # answered once
    pairing.add_estimate(1 * MS, "e1 again")            # a start-up repeat of the same tick
    assert pairing.take_repeat() and not pairing.take_repeat()


def test_a_late_estimate_answers_its_own_tick_never_a_newer_one():
    pairing = TickPairing(latency=0.0)
    pairing.add_joints(1 * MS, "q1")
    pairing.add_joints(2 * MS, "q2")                    # tick 2's joints overtook tick 1's pose
    pairing.add_estimate(1 * MS, "e1")
    assert pairing.match() == (1 * MS, "q1", 1 * MS, "e1")
    pairing.add_estimate(2 * MS, "e2")
    assert pairing.match() == (2 * MS, "q2", 2 * MS, "e2")


def test_a_consumer_one_tick_behind_answers_every_tick_late():
    """Each estimate comes after the next tick's joints (a slow consumer): every tick is
    answered, with its own joints, in order."""
    pairing = TickPairing(latency=0.0)
    pairing.add_joints(0, "q0")
    answers = []
    for tick in range(1, 50):
        pairing.add_joints(tick * MS, f"q{tick}")
        assert pairing.match() is None                  # its estimate is not here yet
        pairing.add_estimate((tick - 1) * MS, f"e{tick - 1}")
        answers.append(pairing.match())
    assert answers == [(t * MS, f"q{t}", t * MS, f"e{t}") for t in range(49)]
    assert pairing.dropped == 0


def test_an_estimate_of_a_tick_answered_otherwise_is_dropped():
    pairing = TickPairing(latency=0.0)
    for tick in (1, 2):
        pairing.add_joints(tick * MS, f"q{tick}")
    pairing.mark_answered(2 * MS)                       # tick 2 held: tick 1 is past too
    pairing.add_estimate(1 * MS, "e1")
    assert pairing.match() is None and pairing.dropped == 1


def test_tracker_latency_window():
    """With 3 ms of latency the pose of tick T is stamped T - 3 ms (0 while the delay fills)."""
    pairing = TickPairing(latency=3e-3)
    pairing.add_joints(5 * MS, "q5")
    pairing.add_estimate(1 * MS, "too old")             # 1 + 3 < 5
    pairing.add_estimate(2 * MS, "e2")
    pairing.add_estimate(6 * MS, "from the future")     # never answers an older tick
    assert pairing.match() == (5 * MS, "q5", 2 * MS, "e2")
    assert pairing.dropped == 1


def test_an_estimate_waits_for_its_pose_and_a_hold_answers_a_tick():
    pairing = TickPairing(latency=0.0)
    pairing.add_joints(1 * MS, "q1")
    pairing.add_estimate(1 * MS, "e1")
    assert pairing.match(usable=lambda stamp: False) is None
    pairing.mark_answered(1 * MS)                       # held instead
    assert pairing.match() is None and pairing.is_answered(1 * MS)


def test_the_newest_tick_is_the_largest_held_whatever_the_arrival_order():
    pairing = TickPairing(latency=0.0, keep=3)
    for tick in (5, 4):
        pairing.add_joints(tick, f"q{tick}")
    assert pairing.newest_tick() == (5, "q5")
    for tick in (1, 2):         # the newest (5) is pushed out of the three held
        pairing.add_joints(tick, f"q{tick}")
    assert pairing.newest_tick() == (4, "q4")
    pairing.add_joints(3, "q3")
    assert pairing.newest_tick() == (3, "q3")
