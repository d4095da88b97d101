"""racer: autonomous drone racing in the line of the TU Delft MAVLab AIRR 2019 winner."""

__version__ = "0.1.0"
