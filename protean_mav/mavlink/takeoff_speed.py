"""ArduCopter 4.2-4.4 drops the DO_CHANGE_SPEED that follows NAV_TAKEOFF: what upload does
about it.

The rule (ArduPilot issue #21080, fixed by PR #25654 for 4.5; docs/sitl.md, "Copter
versions", cites the source): a take-off is flown by the position controller alone, so
WPNav is idle (``AC_WPNav::is_active`` false: no ``update_wpnav`` for 200 ms) when the first
waypoint starts; ``ModeAuto::wp_start`` then calls ``wp_and_spline_init(0, ...)``, which
sets the waypoint speed back to ``WPNAV_SPEED``. A protean copter mission is NAV_TAKEOFF,
DO_CHANGE_SPEED, waypoints, so the vehicle would fly at WPNAV_SPEED (10 m/s by default)
until its next speed item: for a mission without keyed timing, the whole patrol. Speed
items between waypoints (keyed timing's, the endless lap's) are not lost: WPNav is active
there.

The fix chosen: on those versions set ``WPNAV_SPEED`` to the speed the first leg after the
take-off is planned at (recorded for ``upload --restore-params``, as the acceptance radius
is). The DO_CHANGE_SPEED items stay in the mission, so the same upload flies the same way on
4.5. What it costs: ``WPNAV_SPEED`` is also the speed of RTL when ``RTL_SPEED`` is 0 (its
default; ``ModeRTL::init`` calls ``wp_and_spline_init(RTL_SPEED)``), of SmartRTL and GUIDED
go-tos, and of AUTO entered again after another mode (``ModeAuto::init`` re-initialises
WPNav); the upload says so in its output.

``check_takeoff_speed`` is the whole rule as every caller runs it (``upload``, each vehicle
of a fleet upload, ``patrol``'s start): an ArduPilot copter's AUTOPILOT_VERSION, then
``apply_takeoff_speed``.
"""

from __future__ import annotations

from collections.abc import Iterable

from ..errors import LinkError
from ..mission.mavlink_enums import MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_TAKEOFF, is_nav
from .firmware import FirmwareVersion, VersionWatch, loses_takeoff_speed
from .params import ParamClient, _f32, record_old_value

WPNAV_SPEED = "WPNAV_SPEED"  # cm/s (libraries/AC_WPNav/AC_WPNav.cpp)
RTL_SPEED = "RTL_SPEED"  # cm/s, 0: WPNAV_SPEED (ArduCopter/Parameters.cpp)
WPNAV_SPEED_MIN_CMS = 20.0  # AC_WPNav.h WPNAV_WP_SPEED_MIN: wp_and_spline_init raises it
#: DO_CHANGE_SPEED param1 (SPEED_TYPE) values ArduCopter takes as horizontal speed
#: (2 and 3 are climb and descent: ModeAuto::do_change_speed)
_HORIZONTAL_SPEED_TYPES = (0.0, 1.0)


def first_leg_speed_mps(items: Iterable) -> float | None:
    """The horizontal speed a mission's DO_CHANGE_SPEED items have set when the first
    navigation item after its first NAV_TAKEOFF starts (m/s); None when the mission has no
    take-off or no speed item before that leg."""
    speed: float | None = None
    took_off = False
    for it in items:
        cmd = int(it.command)
        if cmd == MAV_CMD_DO_CHANGE_SPEED:
            if float(it.param1) in _HORIZONTAL_SPEED_TYPES and float(it.param2) > 0:
                speed = float(it.param2)
        elif cmd == MAV_CMD_NAV_TAKEOFF:
            took_off = True
        elif is_nav(cmd) and took_off:
            return speed
    return None


def check_takeoff_speed(client: ParamClient, items, restore_dir, *, deadline: float,
                        versions: VersionWatch | None = None, set_params: bool = True
                        ) -> list[str]:
    """The rule for one vehicle about to fly ``items``: on an ArduPilot copter read its
    AUTOPILOT_VERSION (the one ``versions`` kept, whoever asked, else asked now on the
    client's link; None when it never answers), then ``apply_takeoff_speed``; the lines to
    show. Every other vehicle costs no message."""
    vehicle = client.vehicle
    version = None
    if vehicle.is_ardupilot and vehicle.is_copter:
        watch = versions if versions is not None else VersionWatch(client.link)
        try:
            version = watch.read(vehicle, deadline=deadline)
        finally:
            if versions is None:
                watch.close()
    return apply_takeoff_speed(client, items, restore_dir, version, set_params=set_params)


def apply_takeoff_speed(client: ParamClient, items, restore_dir,
                        version: FirmwareVersion | None, *, set_params: bool = True
                        ) -> list[str]:
    """Make a copter that drops the DO_CHANGE_SPEED after NAV_TAKEOFF fly the first leg's
    planned speed: on ArduCopter 4.2-4.4 set WPNAV_SPEED to it (confirmed, the old value
    recorded); the lines to show (none for a vehicle this does not concern)."""
    vehicle = client.vehicle
    affected = loses_takeoff_speed(vehicle, version)
    speed = first_leg_speed_mps(items)
    if affected is False or speed is None:
        if affected is False and vehicle.is_ardupilot and vehicle.is_copter:
            return [f"ArduCopter {version} keeps the DO_CHANGE_SPEED after NAV_TAKEOFF; "
                    f"{WPNAV_SPEED} left alone"]
        return []
    want_cms = speed * 100.0
    if affected is None:
        return [f"warning: {vehicle.describe()} did not answer AUTOPILOT_VERSION: if it runs "
                f"ArduCopter 4.2-4.4 it drops the DO_CHANGE_SPEED after NAV_TAKEOFF and flies "
                f"at {WPNAV_SPEED} instead of the planned {speed:g} m/s until its next speed "
                f"item; {WPNAV_SPEED} left alone (set it to {want_cms:g} cm/s on those "
                f"versions)"]
    why = f"ArduCopter {version} drops the DO_CHANGE_SPEED after NAV_TAKEOFF (ArduPilot #21080)"
    try:
        old = client.read(WPNAV_SPEED)
    except LinkError:
        if set_params:
            raise
        return [f"warning: not checked (--no-set-params): {why}; it flies at {WPNAV_SPEED} "
                f"instead of the planned {speed:g} m/s until its next speed item"]
    if _f32(old.value) == _f32(want_cms):
        return [f"{WPNAV_SPEED} is {old.value:g} cm/s, the first leg's planned {speed:g} m/s "
                f"({why}: nothing to set)"]
    if not set_params:
        return [f"warning: {why}: it will fly at {WPNAV_SPEED} {old.value / 100:g} m/s, not the "
                f"planned {speed:g} m/s, until its next speed item (the whole patrol without "
                f"keyed timing), and the allies' replay is wrong (--no-set-params)"]
    if want_cms < WPNAV_SPEED_MIN_CMS:
        raise LinkError(f"the first leg is planned at {speed:g} m/s, below the "
                        f"{WPNAV_SPEED_MIN_CMS / 100:g} m/s ArduCopter's {WPNAV_SPEED} allows "
                        f"({why}); plan it faster or pass --no-set-params")
    path = record_old_value(restore_dir, vehicle, old)
    new = client.set(WPNAV_SPEED, want_cms, old.param_type)
    return [f"{WPNAV_SPEED} set from {old.value:g} to {new.value:g} cm/s ({speed:g} m/s, the "
            f"first leg's planned speed, confirmed): {why}, fixed in 4.5; the old value is in "
            f"{path} (`upload --restore-params` puts it back, once landed: the vehicle takes "
            f"a new {WPNAV_SPEED} in flight)",
            "cost: " + _cost(client, speed, old.value / 100.0)]


def _cost(client: ParamClient, speed: float, old_mps: float) -> str:
    """What else WPNAV_SPEED sets, with the vehicle's RTL_SPEED."""
    rest = (f"GUIDED go-tos, SmartRTL and AUTO entered again after another mode now fly "
            f"{speed:g} m/s (were {old_mps:g})")
    try:
        rtl = client.read(RTL_SPEED).value
    except LinkError:
        return f"RTL too when {RTL_SPEED} is 0 ({RTL_SPEED} not read); " + rest
    if rtl > 0:
        return f"RTL keeps {RTL_SPEED} {rtl / 100:g} m/s; " + rest
    return f"RTL returns at {speed:g} m/s ({RTL_SPEED} 0: {WPNAV_SPEED}); " + rest
