"""The vehicle's sensor suite (IMU, GPS, barometer, magnetometer) sampled from the plant.

Each sensor has its own rate (an integer multiple of the plant step, checked by the vehicle
schema) and its own random stream spawned from one scenario ``seed``
(``numpy.random.SeedSequence(seed).spawn``), so runs are reproducible and adding a sensor
does not change another sensor's noise.

Sensor faults (:mod:`.faults`, kinds ``gps_outage``, ``gps_jump``, ``imu_bias_step``, ``imu_saturation``,
``mag_interference``, ``baro_freeze``) come from :attr:`SensorSuite.faults`, judged at each sample's time; a
faulty sensor still draws its noise, so the random streams of the other samples do not move.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flightwind_ros.core.faults import FaultSchedule
from flightwind_ros.core.rotations import to_matrix
from flightwind_ros.quad.baro import Barometer
from flightwind_ros.quad.gps import Gps, GpsFix
from flightwind_ros.quad.imu import Imu, ImuSample
from flightwind_ros.quad.magnetometer import Magnetometer
from flightwind_ros.quad.vehicle import Vehicle


@dataclass
class Measurements:
    """New samples produced at one plant step (None / empty when not due)."""

    t_s: float
    imu: ImuSample | None = None
    gps: list[GpsFix] = field(default_factory=list)
    baro_pressure_pa: float | None = None
    baro_altitude_m: float | None = None
    mag_t: np.ndarray | None = None


class SensorSuite:
    """All sensors of ``vehicle``; call :meth:`update` after every plant step."""

    def __init__(self, vehicle: Vehicle, seed: int = 0, plant_dt_s: float | None = None, engine: str | None = None):
        P = vehicle.params
        dt = vehicle.plant_dt_s if plant_dt_s is None else plant_dt_s
        ss = np.random.SeedSequence(seed).spawn(4)
        rngs = [np.random.default_rng(s) for s in ss]
        self.imu = Imu(vehicle, rngs[0], engine=engine)
        self.gps = Gps(vehicle, rngs[1])
        self.baro = Barometer(vehicle, rngs[2])
        self.mag = Magnetometer(vehicle, rngs[3])
        self.decimation = {k: max(1, int(round(1.0 / (P[f"{k}.rate_hz"] * dt)))) for k in ("imu", "gps", "baro", "mag")}
        self.plant_dt_s = dt
        #: the run's fault schedule (sensor kinds are applied; the others ignored)
        self.faults = FaultSchedule()
        self._imu_fault = None
        self._baro_last: tuple | None = None

    def apply_imu_faults(self, t_s: float) -> None:
        """Set the IMU's fault bias and ranges for a sample at ``t_s`` (the batch runner's compiled loop calls
        it at every event, for the samples up to the next one)."""
        from flightwind_ros.quad.faults import IMU_KINDS

        act = tuple(self.faults.active(t_s, *IMU_KINDS))
        if act == self._imu_fault:
            return
        self._imu_fault = act
        ba, bg, ra, rg = [0.0] * 3, [0.0] * 3, None, None
        for f in act:
            if f.kind == "imu_bias_step":
                ba = [a + b for a, b in zip(ba, f["accel_bias_m_s2"])]
                bg = [a + b for a, b in zip(bg, f["gyro_bias_rad_s"])]
            else:
                ra = f["accel_range_m_s2"] if ra is None else min(ra, f["accel_range_m_s2"])
                rg = f["gyro_range_rad_s"] if rg is None else min(rg, f["gyro_range_rad_s"])
        self.imu.accel.set_fault(ba, ra)
        self.imu.gyro.set_fault(bg, rg)

    def update(self, plant, include_imu: bool = True) -> Measurements:
        """Sample every sensor due at the plant's present time (step index = round(t / dt)).

        ``include_imu=False`` skips the IMU (the batch runner's compiled loop samples it)."""
        t = plant.t_s
        k = int(round(t / self.plant_dt_s))
        out = Measurements(t)
        d = self.decimation
        s = plant.state_tuple  # plain floats: avoids building numpy arrays at 1 kHz
        faults = self.faults
        if include_imu and k % d["imu"] == 0:
            if faults:
                self.apply_imu_faults(t)
            dw = plant.derivative()[10:13] if self.imu.mount.has_lever_arm else (0.0, 0.0, 0.0)
            out.imu = self.imu.measure(plant._outputs()[2:5], s[10:13], t, s[13:17], dw)
        if k % d["gps"] == 0:
            self.gps.measure(t, s[0:3], s[3:6])
            if faults:
                self._gps_faults(t)
        if self.gps._queue:
            out.gps = self.gps.poll(t)
        if k % d["baro"] == 0:
            out.baro_pressure_pa, out.baro_altitude_m = self.baro.measure(s[2])
            if faults and faults.active(t, "baro_freeze"):
                if self._baro_last is not None:
                    out.baro_pressure_pa, out.baro_altitude_m = self._baro_last
            else:
                self._baro_last = (out.baro_pressure_pa, out.baro_altitude_m)
        if k % d["mag"] == 0:
            out.mag_t = self.mag.measure(to_matrix(plant.quaternion_wxyz))
            if faults:
                for f in faults.active(t, "mag_interference"):
                    out.mag_t = out.mag_t + 1e-6 * np.asarray(f["field_ut"], float)
        return out

    def _gps_faults(self, t_s: float) -> None:
        """The fix just measured at ``t_s``: dropped in an outage (the receiver has no lock), offset in a jump."""
        q = self.gps._queue
        if self.faults.active(t_s, "gps_outage"):
            q.pop()
            return
        jumps = self.faults.active(t_s, "gps_jump")
        if jumps:
            fix = q[-1]
            fix.position_enu_m = fix.position_enu_m + np.sum([f["offset_enu_m"] for f in jumps], axis=0)
            fix.lat_deg, fix.lon_deg, fix.alt_m = self.gps.frame.to_geodetic(fix.position_enu_m)
            fix.position_enu_m = self.gps.frame.to_enu(fix.lat_deg, fix.lon_deg, fix.alt_m)
