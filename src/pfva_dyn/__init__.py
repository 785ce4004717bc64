"""pfva-dyn: dynamics of robot arms driven by Parallel Force/Velocity Actuators."""

__version__ = "0.1.0"
