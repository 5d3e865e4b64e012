"""A copter's horizontal speed as ArduCopter's WPNav keeps it: the speed part of
``follower.MissionFollower`` (docs/sitl.md, "Copter versions" and "A copter's speed in
flight").

``takeoff_drops_speed`` (protean-sitl ``--copter-version 4.2`` to ``4.4``): ArduCopter
4.2-4.4 flies a take-off, a landing and an RTL without WPNav, and the waypoint started next
re-initialises it at ``WPNAV_SPEED`` (``ModeAuto::wp_start`` -> ``wp_and_spline_init(0)``):
the speed a DO_CHANGE_SPEED set before that waypoint is lost, and the follower goes back to
``default_cruise_mps`` there. Off, it flies 4.5's rule (PR #25654: the commanded speed,
kept as ``desired_speed_override``, is passed on).

``set_speed`` is a DO_CHANGE_SPEED (an item, or the command); the live SITL alone calls the
other two: ``wpnav_speed_changed`` is a WPNAV_SPEED the vehicle took, flown at once only
while WPNav runs on its default (``AC_WPNav::update_wpnav``: ``_check_wp_speed_change``, set
by ``wp_and_spline_init`` when it is given no speed); ``restart_wpnav`` is AUTO entered again
(``ModeAuto::init``: ``wp_and_spline_init()`` at WPNAV_SPEED, the override cleared).
"""

from __future__ import annotations

import math

from ..mission.mavlink_enums import (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
)
from .targets import Target

#: Navigation items ArduCopter flies without WPNav (the position controller alone, or RTL's
#: and LAND's own controllers), and those that start WPNav (``ModeAuto::wp_start``).
_NO_WPNAV = (MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_LAND, MAV_CMD_NAV_RETURN_TO_LAUNCH)
_WP_START = (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_NAV_LAND)


def wpnav_restarts(prev: Target | None, nxt: Target) -> bool:
    """Does ArduCopter re-initialise WPNav when ``nxt`` starts after ``prev``? When WPNav was
    idle through ``prev`` and ``nxt`` flies to a position (a NAV_LAND without one descends
    where it is)."""
    if prev is None or prev.command not in _NO_WPNAV or nxt.command not in _WP_START:
        return False
    return nxt.command != MAV_CMD_NAV_LAND or nxt.has_xy


class WpnavSpeed:
    """``cruise_mps`` (flown now), ``default_cruise_mps`` (WPNAV_SPEED: what a WPNav set up
    at its default flies) and the rules that move them."""

    def _top_speed_mps(self) -> float:
        """The vehicle's top speed now (its limits may change in flight)."""
        raise NotImplementedError

    def _init_speed(self, cruise_speed_mps: float | None, takeoff_drops_speed: bool) -> None:
        top = self._top_speed_mps()
        self.cruise_mps = min(top, cruise_speed_mps or top)
        self.default_cruise_mps = self.cruise_mps
        self.takeoff_drops_speed = takeoff_drops_speed
        #: a DO_CHANGE_SPEED ran since WPNav was set up (4.5's ``desired_speed_override``)
        self.speed_commanded = False
        #: WPNav runs on its default: a changed WPNAV_SPEED is flown at once
        self.speed_follows_param = True

    def set_speed(self, speed_mps: float) -> None:
        """A DO_CHANGE_SPEED (mission item or command): the cruise speed from now on."""
        if speed_mps > 0 and math.isfinite(speed_mps):
            self.cruise_mps = min(float(speed_mps), self._top_speed_mps())
            self.speed_commanded = True

    def wpnav_speed_changed(self, speed_mps: float) -> None:
        """The vehicle's WPNAV_SPEED changed (m/s): the default of every WPNav set up from now
        on, and the speed flown now if WPNav runs on its default (``update_wpnav``)."""
        self.default_cruise_mps = min(float(speed_mps), self._top_speed_mps())
        if self.speed_follows_param:
            self.cruise_mps = self.default_cruise_mps

    def restart_wpnav(self) -> None:
        """AUTO entered again (``ModeAuto::init``): WPNAV_SPEED until the next speed item,
        on every version."""
        self.cruise_mps = self.default_cruise_mps
        self.speed_commanded = False
        self.speed_follows_param = True

    def _wp_start(self, prev: Target | None, nxt: Target) -> None:
        """A copter's navigation item ``nxt`` starts after ``prev``: where WPNav is set up
        again (``ModeAuto::wp_start`` -> ``wp_and_spline_init``), 4.2-4.4 fly WPNAV_SPEED,
        4.5 the commanded speed if one was given (then WPNAV_SPEED is not followed)."""
        if not wpnav_restarts(prev, nxt):
            return
        if self.takeoff_drops_speed or not self.speed_commanded:
            self.cruise_mps = min(self.default_cruise_mps, self._top_speed_mps())
            self.speed_follows_param = True
        else:
            self.speed_follows_param = False
