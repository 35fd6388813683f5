"""The tracker model of the plant: rate, latency, dropouts, outliers, position-only, presets."""
import math

import numpy as np
import pytest

from ctr_sim.plant import SimulatedRobot
from ctr_sim.tracker import (
    MAX_LATENCY,
    PRESETS,
    JointReadings,
    Tracker,
    TrackerModel,
    tracker_model,
)
from ctr_sim.tube import inner_tube
from ctr_sim.validate import InputError

JOINTS = [0.010, 0.0, 0.027]


def poses(ticks):
    """A true pose that changes every tick (X = tick index), so samples can be told apart."""
    return [np.array([float(k), 0.0, 0.0]) for k in range(ticks)]


def test_rate_and_latency_deliver_every_nth_sample_late():
    tracker = Tracker(TrackerModel(rate=250.0, latency=3e-3), dt=1e-3)
    out = [tracker.observe(k * 1e-3, pose) for k, pose in enumerate(poses(20))]
    fresh = [k for k, s in enumerate(out) if s.fresh]
    # sampled at ticks 0, 4, 8, ..., delivered 3 ticks later (tick 0 also at the start)
    assert fresh == [0, 3, 7, 11, 15, 19]
    for k, sample in enumerate(out):
        assert sample.time <= k * 1e-3 + 1e-12
        assert sample.pose[0] == pytest.approx(sample.time * 1e3)   # the pose of its instant
    assert out[10].pose[0] == 4.0 and not out[10].fresh


def test_a_pose_is_read_with_the_joints_of_its_own_tick_or_none():
    readings = JointReadings(1e-3)
    for k in (0, 1, 3, 4):                   # the reading of tick 2 was lost
        readings.add(k * 1e-3, np.full(3, float(k)))
    assert readings.at(1e-3)[0] == 1.0 and readings.at(3e-3 + 1e-7)[0] == 3.0
    assert readings.at(2e-3) is None         # not tick 1's (nor 3's) instead
    assert readings.at(-1e-3) is None and readings.at(5e-3) is None
    assert readings.newest[0] == 4e-3
    # a pose read again between tracker samples keeps its joints once they are pushed out
    readings.at(1e-3)
    for k in range(5, 5 + readings.readings.maxlen):
        readings.add(k * 1e-3, np.full(3, float(k)))
    assert readings.readings.maxlen * 1e-3 > MAX_LATENCY
    assert readings.at(1e-3)[0] == 1.0 and readings.at(3e-3) is None
    readings.clear()
    assert readings.newest is None and readings.at(1e-3) is None


def test_dropout_loses_samples_at_the_requested_rate():
    tracker = Tracker(TrackerModel(dropout=0.3, seed=3), dt=1e-3)
    out = [tracker.observe(k * 1e-3, pose) for k, pose in enumerate(poses(4000))]
    lost = 1.0 - np.mean([s.fresh for s in out])
    assert lost == pytest.approx(0.3, abs=0.03)
    stale = [s for s in out if not s.fresh]
    assert all(s.pose[0] < k for k, s in enumerate(out) if not s.fresh) and stale


def test_outliers_have_their_size_and_rate():
    model = TrackerModel(outlier_rate=0.05, outlier_size=1e-3, seed=5)
    tracker = Tracker(model, dt=1e-3)
    truth = np.zeros(3)
    out = [tracker.observe(k * 1e-3, truth) for k in range(4000)]
    flagged = [s for s in out if s.outlier]
    assert len(flagged) / len(out) == pytest.approx(0.05, abs=0.015)
    assert all(math.hypot(*s.pose[:2]) == pytest.approx(1e-3) for s in flagged)
    assert all(not s.pose[:2].any() for s in out if not s.outlier)


def test_position_only_tracker_gives_no_angle():
    tracker = Tracker(TrackerModel(noise=1e-6, angle_noise=None), dt=1e-3)
    sample = tracker.observe(0.0, np.array([1.0, 2.0, 0.3]))
    assert math.isnan(sample.pose[2]) and np.isfinite(sample.pose[:2]).all()


def test_noise_has_the_requested_spread_in_the_plant():
    plant = SimulatedRobot(inner_tube(), 0.05, 5.0, JOINTS,
                           tracker=TrackerModel(noise=2e-6, angle_noise=1e-4, seed=2))
    errors = np.array([plant.step(JOINTS).tracked_tip - plant.state.tip for _ in range(1500)])
    assert np.std(errors[:, 0]) == pytest.approx(2e-6, rel=0.1)
    assert np.std(errors[:, 2]) == pytest.approx(1e-4, rel=0.1)


def test_presets_by_name_and_fields_over_a_preset():
    assert tracker_model("oct") is PRESETS["oct"] and PRESETS["oct"].position_only
    assert tracker_model(None) == TrackerModel()
    assert PRESETS["em"].noise > PRESETS["optical"].noise > PRESETS["oct"].noise
    changed = tracker_model({"preset": "em", "seed": 4})
    assert changed.noise == PRESETS["em"].noise and changed.seed == 4


@pytest.mark.parametrize("spec, message", [
    ("laser", "tracker: expected one of"),
    ({"noise": -1e-6}, "tracker.noise"),
    ({"rate": 0.0}, "tracker.rate"),
    ({"dropout": 1.0}, "tracker.dropout"),
    ({"outlier_size": 1.0}, "tracker.outlier_size"),
    ({"seed": 1.5}, "tracker.seed"),
    ({"jitter": 1e-6}, "unknown field"),
])
def test_bad_tracker_fields_are_named(spec, message):
    with pytest.raises(InputError, match=message):
        tracker_model(spec)
