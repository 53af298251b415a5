"""Detectors: golden series and the contract every detector class keeps."""

import dataclasses
import math

import numpy as np
import pytest

from monitor.detectors import DETECTORS, Alarm, JumpDetector


def feed(det, values, dt=0.001):
    for k, v in enumerate(values):
        det.update(k * dt, v)
    return det


def noisy(n, seed, level=10.0, sigma=0.1):
    return level + sigma * np.random.default_rng(seed).standard_normal(n)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("direction, jump", [("both", 2.0), ("both", -2.0), ("increase", 2.0),
                                             ("decrease", -2.0)])
def test_step_alarms_at_its_exact_onset_index(seed, direction, jump):
    x = noisy(300, seed)
    x[180:] += jump
    a = feed(JumpDetector(direction=direction), x).alarm
    assert a is not None
    assert a.onset_index == 180 and a.detected_index == 182          # hold = 3
    assert a.onset_time == pytest.approx(0.180) and a.delay == pytest.approx(0.002)
    assert a.direction == ("increase" if jump > 0 else "decrease")
    assert a.before == pytest.approx(10.0, abs=0.1) and a.after == pytest.approx(10 + jump, abs=0.2)


def test_direction_filter_ignores_the_other_side():
    x = noisy(300, 1)
    x[180:] -= 2.0
    assert feed(JumpDetector(direction="increase"), x).alarm is None


def test_flat_series_then_step_uses_the_relative_floor():
    x = np.full(100, 8.0)
    x[60:] = 8.0 * 1.10                        # 10 % > 6 x 1 % floor
    assert feed(JumpDetector(), x).alarm.onset_index == 60
    y = np.full(100, 8.0)
    y[60:] = 8.0 * 1.03                        # 3 % < 6 %: a small network change, not a cliff
    assert feed(JumpDetector(), y).alarm is None


@pytest.mark.parametrize("slope", [1e-3, 0.05, 1.0])
def test_ramp_does_not_alarm(slope):
    x = 10 + slope * np.arange(2000) + noisy(2000, 2, level=0.0, sigma=0.01)
    assert feed(JumpDetector(), x).alarm is None


def test_pure_noise_does_not_alarm():
    for seed in range(3):
        assert feed(JumpDetector(), noisy(3000, seed)).alarm is None
        heavy = 10 + 0.1 * np.random.default_rng(seed).standard_t(3, 3000)
        assert feed(JumpDetector(), heavy).alarm is None


def test_a_spike_is_not_sustained():
    x = noisy(300, 3)
    x[150:152] += 5.0                          # two frames only (hold = 3)
    assert feed(JumpDetector(), x).alarm is None


def test_warmup_holds_the_alarm_back():
    x = noisy(100, 4)
    x[10:] += 5.0                              # before a 20-sample warm-up ends
    a = feed(JumpDetector(warmup=20), x).alarm
    assert a is None or a.onset_index >= 20
    # the default warm-up (5 samples) sees it at once: a crack can come early in a run
    assert feed(JumpDetector(), x).alarm.onset_index == 10


def test_nan_values_carry_no_information():
    x = noisy(300, 6)
    x[180:] += 2.0
    x[100:110] = np.nan
    x[181] = np.nan
    a = feed(JumpDetector(), x).alarm
    assert a.onset_index == 180 and a.detected_index == 183


# --- contract over every detector class ----------------------------------------------------

@pytest.mark.parametrize("cls", DETECTORS.values())
def test_contract(cls):
    det = cls()
    assert det.alarm is None
    assert det.update(0.0, 1.0) is det
    with pytest.raises(AttributeError):
        det.alarm = None                        # read-only verdict
    with pytest.raises(ValueError):
        det.update(0.0, 1.0)                    # time must increase
    with pytest.raises(ValueError):
        det.update(math.nan, 1.0)
    # fires on a big sustained step after a quiet baseline, and the alarm then stays
    det = feed(cls(), np.r_[noisy(200, 0), noisy(100, 1) + 5])
    assert isinstance(det.alarm, Alarm)
    first = det.alarm
    det.update(10.0, 0.0)
    assert det.alarm is first
    assert first.detected_time >= first.onset_time and first.delay >= 0
    assert dataclasses.is_dataclass(first)
    # deterministic
    again = feed(cls(), np.r_[noisy(200, 0), noisy(100, 1) + 5]).alarm
    assert again == first


@pytest.mark.parametrize("cls", DETECTORS.values())
@pytest.mark.parametrize("kwargs", [dict(threshold=0), dict(threshold=-1), dict(warmup=2),
                                    dict(window=5, warmup=10), dict(hold=0), dict(direction="up"),
                                    dict(min_relative_scale=-0.1), dict(min_scale=-1), dict(hold=True)])
def test_bad_hyper_parameters_raise(cls, kwargs):
    with pytest.raises(ValueError):
        cls(**kwargs)
