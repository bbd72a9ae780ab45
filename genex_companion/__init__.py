"""genex-companion: GENEX optimal guidance with obstacle avoidance for PX4 and ArduPilot."""

__version__ = "0.1.0"
