"""
Car constants shared by the nominal HJ model and the simulator
"""
from __future__ import annotations
__all__: list[str] = ['accel_max', 'accel_min', 'control_period', 'footprint_length', 'footprint_width', 'max_steer', 'wheelbase']
accel_max: float = 6.0
accel_min: float = -16.0
control_period: float = 0.1
footprint_length: float = 3.0
footprint_width: float = 1.68
max_steer: float = 0.35
wheelbase: float = 3.0
