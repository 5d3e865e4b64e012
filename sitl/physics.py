"""The physics loop: the wall clock turned into simulated steps, and one step of the vehicle.

``run`` is the one loop thread: receive, step the physics (``protean_mav.sim``'s follower
and kinematics, the same code ``simulate_items`` runs offline) ``speedup`` times faster
than the wall clock, send telemetry, fire protocol timeouts, flush the link, then sleep
until the next step, datagram or timeout is due.
"""

from __future__ import annotations

import select
import time

from protean_mav.mission.mavlink_enums import MAV_MISSION_TYPE_MISSION
from protean_mav.sim.follower import ReachedEvent
from protean_mav.sim.kinematics import COPTER, ROVER, VehicleLimits

_MAVLINK_EPOCH_S = 1420070400  # signing timestamps count from 2015-01-01


class PhysicsRoom:
    """The loop and the vehicle body: ``mover``, ``sim_t``, ``steps``, the followers' stepping.

    One part of ``SitlVehicle`` (sitl/vehicle.py assembles the rooms).
    """

    def run(self, sim_seconds: float | None = None) -> None:
        """Serve until ``stop()`` (or ``sim_seconds`` of simulated time have passed)."""
        if self._link is None:
            self.open()
        speedup = self.cfg.speedup
        wall0 = time.monotonic()
        if self.utc_at_boot_s is None:  # GPS time counts from here (telemetry.gps_utc_s)
            self.utc_at_boot_s = time.time() - self.sim_t
        step0 = self.steps
        self._started.set()
        end_step = None if sim_seconds is None else self.steps + int(round(sim_seconds / self.dt_s))
        while not self._stop.is_set():
            now = self._wall = time.monotonic()
            self._receive(now)
            if speedup > 0:
                due = step0 + int((now - wall0) * speedup / self.dt_s)
                if due - self.steps > 5000:  # cannot keep up: slip instead of bursting
                    step0 -= due - self.steps - 5000
                    due = self.steps + 5000
            else:
                due = self.steps + 10
            if end_step is not None:
                due = min(due, end_step)
            while self.steps < due:
                self._physics_step()
                self._telemetry()
            self._mission_poll(now)
            self._ftp_poll(now)
            if self.cfg.signing_key is not None:
                self.mav.signing.timestamp = max(self.mav.signing.timestamp, self._signing_now())
                self._report_rejects()
            self._link.flush(now)
            if end_step is not None and self.steps >= end_step:
                break
            if speedup > 0:
                next_step_wall = wall0 + (self.steps + 1 - step0) * self.dt_s / speedup
                wake = [next_step_wall, now + 0.05]
                nd = self._link.next_due()
                if nd is not None:
                    wake.append(nd)
                md = self.missions.next_due()
                if md is not None:
                    wake.append(md)
                fd = self._ftp_next_due()
                if fd is not None:
                    wake.append(fd)
                timeout = max(0.0, min(wake) - time.monotonic())
                if timeout > 0:
                    try:
                        select.select([self._link.fileno()], [], [], timeout)
                    except (OSError, ValueError):
                        break

    def _signing_now(self) -> int:
        return int((time.time() - _MAVLINK_EPOCH_S) * 100_000)

    def _limits(self) -> VehicleLimits:
        p = self.params
        if self.kind == COPTER:
            return VehicleLimits(
                kind=COPTER, max_speed_mps=p["SIM_SPEED_MAX"],
                max_accel_mps2=p["WPNAV_ACCEL"] / 100.0,
                max_climb_mps=p["WPNAV_SPEED_UP"] / 100.0,
                max_descent_mps=p["WPNAV_SPEED_DN"] / 100.0,
                max_vert_accel_mps2=p["WPNAV_ACCEL_Z"] / 100.0,
            )
        return VehicleLimits(kind=ROVER, max_speed_mps=p["SIM_SPEED_MAX"],
                             max_accel_mps2=p["ATC_ACCEL_MAX"],
                             max_yaw_rate_dps=p["ATC_STR_RAT_MAX"])

    @property
    def acceptance_radius_m(self) -> float:
        if self.kind == COPTER:
            return self.params["WPNAV_RADIUS"] / 100.0
        return self.params["WP_RADIUS"]

    @property
    def cruise_mps(self) -> float:
        if self.kind == COPTER:
            return self.params["WPNAV_SPEED"] / 100.0
        return self.params["WP_SPEED"]

    def _physics_step(self) -> None:
        dt = self.dt_s
        name = self.mode_names.get(self.custom_mode, "")
        stepped = None
        if not self.armed:
            self.mover.brake(dt)
        elif name == "AUTO" and self.follower is not None:
            f = stepped = self.follower
            f.step(dt)
            if getattr(self.cfg.navigator, "unreachable", False) and not f.finished:
                self._statustext(4, f"Item {f.current_seq} unreachable (obstacle): skipped")
                f.skip_current()
            if f.current_seq >= 0 and f.current_seq != self.mission_current:
                self._set_mission_current(f.current_seq, announce=True)
            if f.finished and self.mission_state == 3:
                self._mission_complete()
        elif name in ("GUIDED", "RTL", "LAND") and self.mode_follower is not None:
            stepped = self.mode_follower
            self.mode_follower.step(dt)
            if self.mode_follower.finished and self.kind == COPTER and name in ("RTL", "LAND"):
                if self.mover.state.z <= 0.05:
                    self._disarm("landed")
        else:
            self.mover.brake(dt)
        for f in (self.follower, self.mode_follower):
            if f is not None and f is not stepped:
                f.t_s += dt  # paused followers keep simulated time (event times, holds)
        self.steps += 1
        self.sim_t = self.steps * dt

    def _on_follower_reached(self, ev: ReachedEvent) -> None:
        self.reached.append(ev)
        if ev.how != "skipped":  # an item given up (unreachable) was not reached
            self.mav.mission_item_reached_send(ev.seq)
        if self.on_reached is not None:
            self.on_reached(ev)

    def _mission_complete(self) -> None:
        self.mission_state = 5  # MISSION_STATE_COMPLETE
        items = self.store.plans[MAV_MISSION_TYPE_MISSION]
        self._statustext(6, f"Mission complete: {len(items) - 1} items")
        self._send_mission_current()
        if self.kind == ROVER:
            self._set_mode(self.modes["HOLD"], quiet=True)
        elif self.mover.state.z <= 0.05 and self.armed:
            self._disarm("landed")
