"""Types of the compiled kernel (sim/_copter_kernel.c); see copter_kernel.fly_copter."""

from collections.abc import Callable

def fly(codes: bytes, x: bytes, y: bytes, z: bytes, radius: bytes, speed: bytes, dt: float,
        accel: float, vmax: float, climb: float, descent: float, vert_accel: float,
        default_radius: float, cruise: float, max_steps: int, start: int,
        hypot: Callable[[float, float], float],
        ) -> tuple[int, bytearray, bytearray, bytearray, bytearray, bytearray,
                   bytearray] | None: ...
