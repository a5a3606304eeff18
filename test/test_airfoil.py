"""Airfoil polar readers and interpolation (flightwind_ros.turbine.airfoil)."""
import math

import numpy as np
import pytest

from flightwind_ros.core.params import ConfigError
from flightwind_ros.core.paths import config_path
from flightwind_ros.turbine.airfoil import (CCBLADE_SMOOTHING, Airfoil, AirfoilSet, read_aerodyn13,
                                            read_airfoilinfo, read_polar, zero_lift_alpha_and_slope)

AD13 = config_path("turbines", "nrel5mw", "airfoils_ad13")
AD15 = config_path("turbines", "nrel5mw", "airfoils_ad15")
NAMES = ["Cylinder1", "Cylinder2", "DU40_A17", "DU35_A17", "DU30_A17", "DU25_A17", "DU21_A17", "NACA64_A17"]


def test_aerodyn13_header_and_table():
    p = read_aerodyn13(AD13 / "DU25_A17.dat")
    assert p.re_million == 1.0
    assert p.header["cn_stall_pos"] == pytest.approx(1.4336)
    # the file repeats its -13 deg row verbatim; the reader keeps one copy
    assert np.all(np.diff(p.alpha_deg) > 0)
    assert np.count_nonzero(p.alpha_deg == -13.0) == 1
    assert p.alpha_deg[0] == -180.0 and p.alpha_deg[-1] == 180.0


def test_airfoilinfo_reads_ua_constants_consistent_with_ad13_header():
    p15 = read_airfoilinfo(AD15 / "DU25_A17.dat")
    p13 = read_aerodyn13(AD13 / "DU25_A17.dat")
    assert p15.ua["alpha0"] == pytest.approx(-3.2)
    assert p15.ua["C_nalpha"] == pytest.approx(6.4462)
    # same DOWEC data set: the AD15 critical Cn values equal the AD13 header's stall Cn values
    assert p15.ua["Cn1"] == pytest.approx(p13.header["cn_stall_pos"])
    assert p15.ua["Cn2"] == pytest.approx(p13.header["cn_stall_neg"])
    assert p15.ua["C_nalpha"] == pytest.approx(p13.header["cn_slope"])
    assert len(p15.alpha_deg) == int(p15.header["NumAlf"])


@pytest.mark.parametrize("name", NAMES)
def test_ad13_and_ad15_tables_agree(name):
    """README: the sets differ only by DU25's -13 deg row and DU21's +-170 deg rows."""
    a = read_polar(AD13 / f"{name}.dat")
    b = read_polar(AD15 / f"{name}.dat")
    common = np.intersect1d(a.alpha_deg, b.alpha_deg)
    ia = np.searchsorted(a.alpha_deg, common)
    ib = np.searchsorted(b.alpha_deg, common)
    np.testing.assert_array_equal(a.cl[ia], b.cl[ib])
    np.testing.assert_array_equal(a.cd[ia], b.cd[ib])


def test_linear_interpolation_hits_table_points():
    p = read_polar(AD13 / "NACA64_A17.dat")
    af = Airfoil(p, "linear")
    cl, cd, cm = af.evaluate(np.radians(p.alpha_deg))
    # the lookup grid is 0.02 deg, table knots are not all on it: error bounded by slope * 0.01 deg
    np.testing.assert_allclose(cl, p.cl, atol=3e-3)
    np.testing.assert_allclose(cd, p.cd, atol=3e-3)
    np.testing.assert_allclose(cm, p.cm, atol=3e-3)


def test_ccblade_spline_respects_its_smoothing_bound():
    """RectBivariateSpline with s bounds the residual sum of squares over both identical Re columns."""
    p = read_polar(AD13 / "DU30_A17.dat")
    af = Airfoil(p, "ccblade")
    cl, cd, _ = af.evaluate(np.radians(p.alpha_deg))
    assert 2 * np.sum((cl - p.cl) ** 2) <= CCBLADE_SMOOTHING["cl"] * 1.05
    assert 2 * np.sum((cd - p.cd) ** 2) <= CCBLADE_SMOOTHING["cd"] * 1.05
    assert np.max(np.abs(cl - p.cl)) > 1e-3          # it does smooth


def test_alpha_wraps_periodically():
    af = Airfoil(read_polar(AD13 / "DU21_A17.dat"))
    x = np.radians(np.array([-170.0, -20.0, 5.0, 33.0, 179.0]))
    for k in (-1, 1, 2):
        np.testing.assert_allclose(af.evaluate(x + 2 * math.pi * k)[0], af.evaluate(x)[0], atol=1e-9)


def test_airfoil_set_gathers_each_elements_polar():
    files = [AD13 / f"{n}.dat" for n in NAMES]
    aset = AirfoilSet.from_files(files)
    alpha = np.radians(np.array([4.0, 4.0, 4.0]))
    cl, cd, _ = aset.evaluate(alpha, np.array([0, 5, 7]))
    assert cl[0] == 0.0 and cd[0] == pytest.approx(0.5, abs=1e-3)      # cylinder
    assert cl[1] == pytest.approx(aset.airfoils[5].evaluate(alpha[1])[0])
    assert cl[2] == pytest.approx(aset.airfoils[7].evaluate(alpha[2])[0])


def test_lift_slope_fit_is_thin_airfoil_like():
    """Fitted attached-flow slope of the thin NACA64 section is near the thin-airfoil 2 pi per rad."""
    af = Airfoil(read_polar(AD13 / "NACA64_A17.dat"), "linear")
    a0, slope = zero_lift_alpha_and_slope(af)
    assert -6.0 < math.degrees(a0) < -2.0             # cambered: negative zero-lift angle
    assert 0.8 * 2 * math.pi < slope < 1.25 * 2 * math.pi


def _write(tmp_path, rows, name="foil.dat"):
    path = tmp_path / name
    head = ["title", "title", "title", "1 n", "1.0 re", "0 ctrl", "10 stall", "0 a0", "6 slope",
            "1.2 cn+", "-0.8 cn-", "0 acd", "0.01 cdmin"]
    path.write_text("\n".join(head + [" ".join(map(str, r)) for r in rows] + ["EOT"]) + "\n")
    return path


@pytest.mark.parametrize("rows, words", [
    ([(-180, 0, 0.1, 0), (10, 1, 0.1, 0), (5, 0.5, 0.1, 0), (180, 0, 0.1, 0)], "increasing"),
    ([(-10, 0, 0.1, 0), (10, 1, 0.1, 0)], "-180..180"),
    ([(-180, 0, 0.1, 0)], "too short|at least 2"),
])
def test_bad_tables_give_config_errors(tmp_path, rows, words):
    with pytest.raises(ConfigError, match=words):
        read_polar(_write(tmp_path, rows))


def test_missing_file_is_config_error(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        read_polar(tmp_path / "nope.dat")


def test_unknown_smoothing_is_config_error():
    with pytest.raises(ConfigError, match="polar_smoothing"):
        Airfoil(read_polar(AD13 / "DU21_A17.dat"), "cubic")
