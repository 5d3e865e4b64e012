"""The mission model: what a patrol mission is, read and written, before any transport.

- ``spec``: ``GeoMission`` (WGS84, as a file says it), ``LocalMission`` (ENU metres) and
  ``MissionParams``;
- ``geojson``: the mission GeoJSON read (every rule, one message style), localised, and
  written back normalised (``mission_document``, what a key stores); ``gis``: the same from
  GeoPackage / Shapefile / KML;
- ``frame``: the local ENU plane (pyproj);
- ``items``: ``MissionItem``, the home item, renumbering and comparison; ``item_builder``:
  planned positions to mission items and the fence; ``mavlink_enums``: the MAVLink numbers
  the items use (from pymavlink's dialect);
- ``start_time``: the mission start time and start.json;
- ``bundled``: the example missions shipped in the wheel.

Nothing here imports ``protean_mav.mavlink``: the transport sits above the model
(tests/test_architecture.py checks it).
"""
