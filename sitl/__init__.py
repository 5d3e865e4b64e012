"""protean-sitl: a kinematic MAVLink vehicle on UDP that real ground stations fly.

``Vehicle(SitlConfig(...)).start()`` runs one vehicle in a background thread;
``protean-sitl`` (``python -m protean_mav.sitl``) runs it as a program. See docs/sitl.md.
"""

from .vehicle import SitlConfig, SitlVehicle, Vehicle

__all__ = ["SitlConfig", "SitlVehicle", "Vehicle"]
