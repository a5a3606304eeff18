"""ROSCO as the ``turbine_controller`` node (``controller_type: rosco``): the lockstep graph equals the batch runner.

The node feeds ROSCO from the graph's topics (``/turbine/shaft``: speeds, generator torque, azimuth;
``blade_pitch``; ``wind``), the batch runner from the plant objects: the same records where ROSCO's
NREL-5MW configuration reads them (its tower damper and power reference tracking, which would read the
tower acceleration and measured power, are off), so both runs must agree to ROSCO's float32 arithmetic.
"""
import numpy as np
import pytest
from turbine_graph_pair import graph_and_batch

from flightwind_ros.turbine.rosco import rosco_available

pytestmark = pytest.mark.skipif(not rosco_available(), reason="ROSCO not installed (pip install --no-deps rosco)")


def test_rosco_node_in_lockstep_graph_matches_batch(tmp_path):
    duration = 3.0
    over = {"scenario": {"record_every": 1}}
    res, batch, m = graph_and_batch(tmp_path, "turbine_rosco_turbulent.yaml", over, duration,
                                    ["/turbine/shaft", "/turbine/generator_command", "/turbine/pitch_command"],
                                    "rosco")
    w = np.array([x.velocity[0] for _, x in m["/turbine/shaft"]])
    tq = np.array([x.effort[0] for _, x in m["/turbine/generator_command"]])
    pc = np.array([x.position[0] for _, x in m["/turbine/pitch_command"]])
    n = len(batch["t_s"])
    assert len(w) == n and len(tq) >= n - 1
    assert np.std(batch["torque_command_nm"]) > 1.0            # ROSCO is acting, not holding its start values
    k = min(len(tq), n)
    assert np.abs(tq[:k] - batch["torque_command_nm"][:k]).max() < 1e-3 * 43093.55
    assert np.abs(pc[:k] - batch["pitch_command_rad"][:k]).max() < 1e-4
    assert np.abs(w - batch["rotor_speed_rad_s"]).max() < 1e-6
