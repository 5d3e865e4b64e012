"""The copter patrol's small yard loop (50 m x 30 m around the SITL's home, t_max 150 s:
about one zig-zag item a second), shared by the SITL patrol test and the lap-speed test."""

from __future__ import annotations

import numpy as np

HOME = (8.545594, 47.397742)  # the SITL's default home (lon, lat)
ALT_M = 10.0


def yard_mission() -> dict:
    dlon, dlat = 50.0 / (111320.0 * np.cos(np.radians(HOME[1]))), 30.0 / 111320.0
    lon, lat = HOME
    route = [[lon, lat], [lon + dlon, lat], [lon + dlon, lat + dlat], [lon, lat + dlat],
             [lon, lat]]
    props = {"role": "patrol", "name": "yard loop", "vehicle": "copter", "altitude_m": ALT_M,
             "max_speed_mps": 4.0, "tmax_s": 150, "laps": 1, "alpha_m": 3.0,
             "acceptance_radius_m": 0.8}
    return {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": props,
         "geometry": {"type": "LineString", "coordinates": route}}]}
