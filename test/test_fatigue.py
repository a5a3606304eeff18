"""Rainflow counting and damage-equivalent loads against ASTM E1049-85 and closed forms."""
import numpy as np
import pytest
import rainflow

from flightwind_ros.analysis import fatigue

# ASTM E1049-85 (reapproved 2017), Fig. 6 rainflow example: peaks and valleys A..I.
ASTM_HISTORY = [-2, 1, -3, 5, -1, 3, -4, 4, -2]
# Hand derivation with the §5.4.4 rules (X = newest range, Y = previous, S = start):
#  C: X=|C-B|=4 >= Y=|B-A|=3, Y holds S -> half cycle 3, S=B
#  D: X=8 >= Y=|C-B|=4, Y holds S -> half cycle 4, S=C
#  G: X=|G-F|=7 >= Y=|F-E|=4, no S -> full cycle 4 (E-F); then X=|G-D|=9 >= Y=|D-C|=8, S -> half cycle 8, S=D
#  end: residue D-G 9, G-H 8, H-I 6 counted as half cycles
ASTM_TABLE = [(3.0, 0.5), (4.0, 1.5), (6.0, 0.5), (8.0, 1.0), (9.0, 0.5)]


def test_astm_e1049_example_cycle_table():
    assert fatigue.cycle_table(ASTM_HISTORY) == ASTM_TABLE


def test_astm_example_del_from_hand_table():
    # DEL_m = (sum n S^m / N_eq)^(1/m), with the hand-derived table
    n_eq = 4.0
    for m in (3, 4, 10):
        expected = (sum(c * r ** m for r, c in ASTM_TABLE) / n_eq) ** (1 / m)
        assert fatigue.damage_equivalent_load(ASTM_HISTORY, m, n_eq) == pytest.approx(expected, rel=1e-12)


def test_del_matches_library_count_on_random_series():
    x = np.cumsum(np.random.default_rng(7).standard_normal(5000))
    cycles = rainflow.count_cycles(x)
    for m in fatigue.WOHLER_EXPONENTS:
        ref = (sum(c * r ** m for r, c in cycles) / 1234.0) ** (1 / m)
        assert fatigue.damage_equivalent_load(x, m, 1234.0) == pytest.approx(ref, rel=1e-12)


def test_sine_del_equals_its_range_at_its_cycle_count():
    # k full cycles of amplitude A: every range is 2A, so DEL at N_eq = k is 2A for any m
    t = np.linspace(0, 50, 50 * 64 + 1)  # 50 cycles of 1 Hz
    x = 3.0 * np.sin(2 * np.pi * t + np.pi / 2)  # starts and ends at a peak: no residue half cycles
    for m in (3, 4, 10):
        assert fatigue.damage_equivalent_load(x, m, 50.0) == pytest.approx(6.0, rel=1e-9)


def test_two_block_loading_closed_form():
    # 100 cycles of range 2 then 10 cycles of range 10 (levels around zero)
    x = np.concatenate([np.tile([1.0, -1.0], 100), np.tile([5.0, -5.0], 10), [0.0]])
    for m in (3, 4, 10):
        cyc = fatigue.rainflow_cycles(x)
        expected = (np.sum(cyc[:, 2] * cyc[:, 0] ** m) / 1e7) ** (1 / m)
        got = fatigue.damage_equivalent_load(x, m, 1e7)
        assert got == pytest.approx(expected, rel=1e-12)
        # bounds of the closed form: 100*2^m + 10*10^m damage, give or take the half cycles at the joints
        lo = ((99 * 2 ** m + 9 * 10 ** m) / 1e7) ** (1 / m)
        hi = ((101 * 2 ** m + 11 * 10 ** m) / 1e7) ** (1 / m)
        assert lo <= got <= hi


def test_del_table_states_reference():
    x = np.sin(np.linspace(0, 200 * np.pi, 20001))
    d = fatigue.del_table(x, duration_s=100.0)
    assert d["n_eq"] == 100.0 and d["f_eq_hz"] == 1.0 and "1 Hz" in d["basis"]
    assert set(d["del"]) == {"m3", "m4", "m10"}
    d7 = fatigue.del_table(x, duration_s=100.0, n_eq=1e7)
    assert d7["n_eq"] == 1e7 and d7["f_eq_hz"] is None
    # scaling law: DEL ~ N_eq^(-1/m)
    assert d7["del"]["m4"] == pytest.approx(d["del"]["m4"] * (100.0 / 1e7) ** 0.25, rel=1e-12)
    with pytest.raises(ValueError):
        fatigue.damage_equivalent_load(x, 3, 0.0)


def test_miner_damage_of_constant_amplitude():
    # N cycles at the S-N reference stress give damage N / n_ref
    x = np.tile([1.0, -1.0], 500)
    assert fatigue.miner_damage(x, 4, s_ref=2.0, n_ref=1000.0) == pytest.approx(0.4995, rel=1e-3)
