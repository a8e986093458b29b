"""PrefLab: human-in-the-loop preference-learning user studies."""

__version__ = "0.1.0"
