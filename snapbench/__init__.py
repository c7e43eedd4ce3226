"""snapbench: design, characterise and play soft inflatable conical-shell actuators."""

__version__ = "0.1.0"
