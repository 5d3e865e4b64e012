"""protean-sitl: a kinematic MAVLink vehicle on UDP that real ground stations fly.

``SitlVehicle(SitlConfig(...)).start()`` runs one vehicle in a background thread;
``protean-sitl`` (``python -m protean_mav.sitl``) runs it as a program. See docs/sitl.md.
"""

from .vehicle import SitlConfig, SitlVehicle

__all__ = ["SitlConfig", "SitlVehicle"]
