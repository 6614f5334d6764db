"""The map commands: ``commap map`` (a scenario's map as a run loads it) and ``commap scenario new``."""
