"""Scenarios: their types and banks, CommonRoad I/O (the only place that sees lxml), the synthetic and
naturalistic generators, verification, selection, sets on disk and their bank cache."""
