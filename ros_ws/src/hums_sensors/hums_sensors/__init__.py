"""HUMS sensor models: tip response, non-rotating hub loads, fuselage accelerometers, tacho."""
from .sensors import GROUPS, SENSOR_NAMES, SensorError, SensorSet

__all__ = ['GROUPS', 'SENSOR_NAMES', 'SensorError', 'SensorSet']
