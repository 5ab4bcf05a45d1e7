"""lpv_hinf: gain-scheduled / LPV H-infinity control of flexible robot axes."""
__version__ = "0.1.0"
