"""greenhouse_ros: a lettuce greenhouse under economic and neural MPC (version only; no stage)."""

__version__ = '0.3.0'
