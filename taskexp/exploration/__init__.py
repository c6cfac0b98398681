"""Exploration noise models and task-space entropy measurement (thesis ch. 4)."""
