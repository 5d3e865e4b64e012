"""Types of the compiled kernel (sim/_rover_kernel.c); see closed_form._fly_compiled."""

from collections.abc import Callable
from typing import Any

Buffer = Any  # numpy arrays (the buffer protocol)

def fly(codes: Buffer, x: Buffer, y: Buffer, radius: Buffer, speed: Buffer, dt: float,
        accel: float, max_turn: float, vmax: float, default_radius: float, cruise: float,
        max_steps: int, zr_left: float, zi_left: float, zr_right: float, zi_right: float,
        start: int, hypot: Callable[[float, float], float],
        arc_offset: Callable[..., tuple[float, float]],
        ) -> tuple[int, int, bytearray, bytearray, bytearray, bytearray, bytearray,
                   bytearray, bytearray, bytearray, bytearray] | None: ...
