"""The live graph for Foxglove (``flightwind station --foxglove``): a Foxglove WebSocket server (foxglove-sdk).

Channels (published at ``rate_hz`` from the station's decimated state):

* ``/tf`` — ``foxglove.FrameTransforms``: ``map -> base_link`` (the vehicle's pose, ENU), ``map -> nacelle``
  (hub height), ``nacelle -> rotor`` (azimuth about the rotor axis x), ``rotor -> blade_k`` (120 deg apart,
  pitched about the blade axis z);
* ``/scene`` — ``foxglove.SceneUpdate``: the vehicle (cube in ``base_link``), the turbine's tower
  (cylinder in ``map``), nacelle and blades (cubes in their frames, frame-locked), so Foxglove's 3D panel
  animates the run;
* ``/flightwind/quad`` and ``/flightwind/turbine`` — JSON with a JSON schema: the page's signals
  (``t_s`` simulated time, then ``signal: value``) for Foxglove's plot panels.

Parameters capability: the page's controls (``<node>:<parameter>``, e.g.
``/quad/quad_controller:controller.position.q_position``); a set goes through the node's
set-parameters service like the page's, and a rejection leaves the value as it was.
"""
from __future__ import annotations

import math
import threading

import foxglove

from .commands import CONTROLS
from .web import HUB_HEIGHT_M, ROTOR_RADIUS_M

QUAD_KEYS = ["quad.x_m", "quad.y_m", "quad.z_m", "quad.roll_deg", "quad.pitch_deg", "quad.yaw_deg",
             "quad.ref_x_m", "quad.ref_y_m", "quad.ref_z_m", "quad.error_m", "quad.battery_v", "quad.soc_pct"]
TURBINE_KEYS = ["turbine.wind_m_s", "turbine.rotor_rpm", "turbine.pitch_deg", "turbine.gen_torque_knm",
                "grid.p_elec_mw", "grid.v_rms_pu", "grid.i_q_pu", "turbine.tower_base_my_mnm"]


def json_schema(keys: list[str]) -> dict:
    return {"type": "object", "properties": {"t_s": {"type": "number"}, **{k: {"type": "number"} for k in keys}},
            "required": ["t_s"]}


def axis_angle(axis: str, angle_rad: float) -> tuple:
    """(w, x, y, z) of a rotation about x, y or z."""
    s, c = math.sin(0.5 * angle_rad), math.cos(0.5 * angle_rad)
    return (c, s if axis == "x" else 0.0, s if axis == "y" else 0.0, s if axis == "z" else 0.0)


def multiply(a: tuple, b: tuple) -> tuple:
    """Hamilton product of two (w, x, y, z) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def quaternion(q: tuple):
    """foxglove Quaternion of (w, x, y, z)."""
    from foxglove.messages import Quaternion

    return Quaternion(w=q[0], x=q[1], y=q[2], z=q[3])


def frame_transforms(latest: dict, stamp):
    """``/tf`` of the present state."""
    from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Vector3

    tfs = []
    if "quad.x_m" in latest:
        tfs.append(FrameTransform(timestamp=stamp, parent_frame_id="map", child_frame_id="base_link",
                                  translation=Vector3(x=latest["quad.x_m"], y=latest["quad.y_m"], z=latest["quad.z_m"]),
                                  rotation=Quaternion(x=latest["quad.qx"], y=latest["quad.qy"], z=latest["quad.qz"],
                                                      w=latest["quad.qw"])))
    if "turbine.azimuth_rad" in latest:
        tfs.append(FrameTransform(timestamp=stamp, parent_frame_id="map", child_frame_id="nacelle",
                                  translation=Vector3(x=-100.0, y=0.0, z=HUB_HEIGHT_M),
                                  rotation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))
        tfs.append(FrameTransform(timestamp=stamp, parent_frame_id="nacelle", child_frame_id="rotor",
                                  translation=Vector3(x=-5.0, y=0.0, z=0.0),
                                  rotation=quaternion(axis_angle("x", latest["turbine.azimuth_rad"]))))
        pitch = math.radians(latest.get("turbine.pitch_deg", 0.0))
        for k in range(3):
            rot = multiply(axis_angle("x", 2 * math.pi * k / 3), axis_angle("z", pitch))
            tfs.append(FrameTransform(timestamp=stamp, parent_frame_id="rotor", child_frame_id=f"blade_{k + 1}",
                                      translation=Vector3(x=0.0, y=0.0, z=0.0), rotation=quaternion(rot)))
    return FrameTransforms(transforms=tfs)


def scene_update(stamp):
    """``/scene``: the vehicle and the turbine as primitives in their frames."""
    from foxglove.messages import (Color, CubePrimitive, CylinderPrimitive, Pose, Quaternion, SceneEntity,
                                   SceneUpdate, Vector3)

    def pose(x=0.0, y=0.0, z=0.0):
        return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))

    grey, white, blue = Color(r=0.6, g=0.6, b=0.6, a=1.0), Color(r=0.95, g=0.95, b=0.95, a=1.0), \
        Color(r=0.1, g=0.4, b=0.8, a=1.0)
    ents = [
        SceneEntity(timestamp=stamp, frame_id="base_link", id="quad", frame_locked=True,
                    cubes=[CubePrimitive(pose=pose(), size=Vector3(x=0.45, y=0.45, z=0.08), color=blue)]),
        SceneEntity(timestamp=stamp, frame_id="map", id="tower", cylinders=[CylinderPrimitive(
            pose=pose(-100.0, 0.0, HUB_HEIGHT_M / 2), size=Vector3(x=5.0, y=5.0, z=HUB_HEIGHT_M),
            bottom_scale=1.0, top_scale=0.65, color=grey)]),
        SceneEntity(timestamp=stamp, frame_id="nacelle", id="nacelle", frame_locked=True,
                    cubes=[CubePrimitive(pose=pose(4.0), size=Vector3(x=12.0, y=4.0, z=4.0), color=grey)]),
    ]
    for k in range(3):
        ents.append(SceneEntity(timestamp=stamp, frame_id=f"blade_{k + 1}", id=f"blade_{k + 1}", frame_locked=True,
                                cubes=[CubePrimitive(pose=pose(z=ROTOR_RADIUS_M / 2),
                                                     size=Vector3(x=0.6, y=3.5, z=ROTOR_RADIUS_M), color=white)]))
    return SceneUpdate(entities=ents)


class _Listener(foxglove.ServerListener):
    """Foxglove parameter requests -> the station node's parameter requests (blocking, bounded)."""

    def __init__(self, node, timeout_s: float = 5.0):
        super().__init__()
        self.node = node
        self.timeout_s = timeout_s
        self.by_name = {f"{c.node}:{c.param}": c for c in CONTROLS}

    def _call(self, fn, *args):
        done = threading.Event()
        out = {}

        def cb(ok, value):
            out["ok"], out["value"] = ok, value
            done.set()
        fn(*args, cb)
        done.wait(self.timeout_s)
        return out.get("ok", False), out.get("value")

    def on_get_parameters(self, client, param_names, request_id=None):
        out = []
        # only the nodes the graph has: a get of an absent node would wait out the service timeout for nothing
        present = {f"{ns.rstrip('/')}/{n}" for n, ns in self.node.get_node_names_and_namespaces()}
        for name in (param_names or list(self.by_name)):
            c = self.by_name.get(name)
            if c is None or c.node not in present:
                continue
            ok, v = self._call(self.node.request_get, c.node, c.param)
            if ok:
                out.append(foxglove.Parameter(name, value=v))
        return out

    def on_set_parameters(self, client, parameters, request_id=None):
        for p in parameters:
            c = self.by_name.get(p.name)
            if c is not None:
                self._call(self.node.request_set, c.node, c.param, p.get_value())
        return self.on_get_parameters(client, [p.name for p in parameters], request_id)


class FoxgloveBridge:
    """The Foxglove WebSocket server and its publishing thread."""

    def __init__(self, node, host: str = "127.0.0.1", port: int = 8765, rate_hz: float = 10.0):
        self.node = node
        self.host, self.port, self.rate_hz = host, port, rate_hz
        self._stop = threading.Event()
        self.server = None
        self.thread = threading.Thread(target=self._loop, name="station-foxglove", daemon=True)

    def start(self) -> None:
        from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel

        self.server = foxglove.start_server(name="flightwind station", host=self.host, port=self.port,
                                            capabilities=[foxglove.Capability.Parameters],
                                            server_listener=_Listener(self.node))
        self.tf = FrameTransformsChannel("/tf")
        self.scene = SceneUpdateChannel("/scene")
        self.quad = foxglove.Channel("/flightwind/quad", schema=json_schema(QUAD_KEYS))
        self.turbine = foxglove.Channel("/flightwind/turbine", schema=json_schema(TURBINE_KEYS))
        self.thread.start()

    def _loop(self) -> None:
        from foxglove.messages import Timestamp

        k = 0
        while not self._stop.wait(1.0 / self.rate_hz):
            st = self.node.state
            with st.lock:
                latest = dict(st.latest)
                t = st.sim_time_s
            stamp = Timestamp(sec=int(t), nsec=int(round((t - int(t)) * 1e9)) % 1_000_000_000)
            log_ns = int(t * 1e9)
            self.tf.log(frame_transforms(latest, stamp), log_time=log_ns)
            if k % int(max(1, self.rate_hz)) == 0:   # the scene once a second (its entities are frame-locked)
                self.scene.log(scene_update(stamp), log_time=log_ns)
            for ch, keys in ((self.quad, QUAD_KEYS), (self.turbine, TURBINE_KEYS)):
                vals = {key: latest[key] for key in keys if key in latest}
                if vals:
                    ch.log({"t_s": t, **vals}, log_time=log_ns)
            k += 1

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(2.0)
        if self.server is not None:
            self.server.stop()
