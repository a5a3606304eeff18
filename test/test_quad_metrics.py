"""Run metrics of ``analysis.quad_metrics`` on synthetic signals whose answer is known by construction.

"Attitude oscillation" is the oscillation of the attitude about its commanded value: half peak-to-peak of
roll/pitch high-passed (zero phase, 4th-order Butterworth) above 1 Hz — between the position loop's
bandwidth (0.46 Hz) and the attitude loop's crossover (1.6 Hz). A commanded bank (figure-8: 0.125/0.25 Hz)
and a steady lean into the wind are not oscillation; the old definition (half peak-to-peak of the angle)
counted them and reported 22.8° for a figure-8.
"""
import math

import numpy as np
import pytest

from flightwind_ros.analysis import quad_metrics as qm
from flightwind_ros.core.rotations import from_euler

FS = 100.0


def quats(roll_deg, pitch_deg, yaw_deg=None):
    yaw = np.zeros_like(roll_deg) if yaw_deg is None else yaw_deg
    return np.array([from_euler(math.radians(r), math.radians(p), math.radians(y))
                     for r, p, y in zip(roll_deg, pitch_deg, yaw)])


def lean(t, t0, amp_deg, tau_s=0.35):
    """A lean into a wind step at t0: first-order rise with the position loop's time constant."""
    return np.where(t >= t0, amp_deg * (1 - np.exp(-np.clip(t - t0, 0, None) / tau_s)), 0.0)


@pytest.fixture(scope="module")
def synthetic():
    t = np.arange(0, 20.0, 1 / FS)
    # commanded: 15° steady bank + a 20° figure-8-like bank at 0.25 Hz; a steady 10° lean in pitch
    roll_cmd = 15.0 + 20.0 * np.sin(2 * np.pi * 0.25 * t)
    pitch_cmd = np.full_like(t, 10.0)
    # the attitude loop's own oscillation: 3° at 3 Hz in roll, 1.5° at 2 Hz in pitch
    roll = roll_cmd + 3.0 * np.sin(2 * np.pi * 3.0 * t + 0.3)
    pitch = pitch_cmd + 1.5 * np.sin(2 * np.pi * 2.0 * t)
    return t, roll, pitch, roll_cmd, pitch_cmd


def test_oscillation_about_the_command_recovers_the_known_amplitude(synthetic):
    t, roll, pitch, *_ = synthetic
    q = quats(roll, pitch)
    osc = qm.attitude_oscillation_deg(t, q)
    assert osc["roll"] == pytest.approx(3.0, rel=0.01)
    assert osc["pitch"] == pytest.approx(1.5, rel=0.01)
    # the old figure (angle's own half peak-to-peak) counts the bank: ~23° of "oscillation"
    exc = qm.attitude_excursion_deg(t, q)
    assert exc["roll"] == pytest.approx(23.0, abs=0.3) and exc["pitch"] == pytest.approx(1.5, rel=0.02)


def test_commanded_bank_and_steady_lean_are_not_oscillation(synthetic):
    t, _, _, roll_cmd, pitch_cmd = synthetic
    osc = qm.attitude_oscillation_deg(t, quats(roll_cmd, pitch_cmd))
    assert osc["roll"] < 0.01 and osc["pitch"] < 1e-6        # 20° at 0.25 Hz leaves < 0.01°, a steady lean 0


def test_a_fast_lean_leaks_a_tenth_of_its_size():
    """The documented limit of a high-pass: a 10° lean building up with the position loop's time constant
    (0.35 s, corner 0.45 Hz) has spectrum above 1 Hz; about 10 % of it is counted."""
    t = np.arange(0, 20.0, 1 / FS)
    osc = qm.attitude_oscillation_deg(t, quats(lean(t, 6.0, 10.0), np.zeros_like(t)))
    assert 0.3 < osc["roll"] < 1.0


def test_oscillation_is_the_same_from_jittered_bag_stamps(synthetic):
    t, roll, pitch, *_ = synthetic
    rng = np.random.default_rng(0)
    tj = t + rng.uniform(-2e-4, 2e-4, t.size)                # ±0.2 ms stamp jitter of a recorded bag
    osc = qm.attitude_oscillation_deg(tj, quats(roll, pitch))
    assert osc["roll"] == pytest.approx(3.0, rel=0.05) and osc["pitch"] == pytest.approx(1.5, rel=0.05)


def test_oscillation_cannot_be_resolved_from_a_slow_log():
    t = np.arange(0, 20.0, 0.5)                               # 2 Hz log: a 1 Hz high-pass is not resolvable
    osc = qm.attitude_oscillation_deg(t, quats(np.zeros_like(t), np.zeros_like(t)))
    assert math.isnan(osc["roll"]) and math.isnan(osc["pitch"])


@pytest.mark.parametrize("osc_deg,z_err_m,passes,reason", [
    (1.0, 0.10, True, "< 5.0 deg"),
    (6.0, 0.10, False, "attitude loop bandwidth too low"),
    (1.0, 0.40, False, "altitude loop gain too low"),
])
def test_wind_step_verdict(osc_deg, z_err_m, passes, reason):
    """The seed's wind-step test on a hover that leans 8° into the step (commanded, not oscillation) and then
    oscillates at 2.5 Hz with a known amplitude (a limit cycle); z error a known bump."""
    t = np.arange(0, 10.0, 1 / FS)
    roll = -lean(t, 2.0, 8.0) + osc_deg * np.sin(2 * np.pi * 2.5 * np.clip(t - 2.0, 0, None))
    z_ref = np.full_like(t, 1.5)
    z = z_ref + z_err_m * np.exp(-((t - 3.0) / 0.5) ** 2)
    d = qm.disturbance_verdict(t, z, z_ref, quats(roll, np.zeros_like(t)), 2.0)
    assert d["pass"] is passes
    assert any(reason in r for r in d["reasons"]), d["reasons"]
    assert d["z_error_max_m"] == pytest.approx(z_err_m, rel=1e-3)
    assert 0.99 * osc_deg <= d["roll_oscillation_deg"] < osc_deg + 0.1 * 8.0   # + the fast lean's leak (< 10 %)
    assert d["roll_excursion_deg"] > 4.0          # the old definition: half of the 8° lean, plus the ringing


def test_compute_metrics_uses_the_scenario_corner():
    t = np.arange(0, 10.0, 1 / FS)
    roll = 2.0 * np.sin(2 * np.pi * 0.6 * t)                  # 0.6 Hz: below 1 Hz, above 0.2 Hz
    q = quats(roll, np.zeros_like(t))
    zero = np.zeros_like(t)
    data = {"t_s": t, "x_m": zero, "y_m": zero, "z_m": zero, "ref_x_m": zero, "ref_y_m": zero, "ref_z_m": zero,
            "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3], "vx_m_s": zero, "vy_m_s": zero,
            "vz_m_s": zero, "est_x_m": zero, "est_y_m": zero, "est_z_m": zero, "est_vx_m_s": zero,
            "est_vy_m_s": zero, "est_vz_m_s": zero, "est_qw": q[:, 0], "est_qx": q[:, 1], "est_qy": q[:, 2],
            "est_qz": q[:, 3], "battery_v": zero + 16, "battery_a": zero + 8, "battery_soc": zero + 1}
    default = qm.compute_metrics(data, {})
    low = qm.compute_metrics(data, {"oscillation_highpass_hz": 0.2})
    assert default["attitude_oscillation_deg"]["roll"] < 0.5
    assert low["attitude_oscillation_deg"]["roll"] == pytest.approx(2.0, rel=0.05)
    assert low["attitude_oscillation_highpass_hz"] == 0.2
