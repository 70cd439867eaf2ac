"""Scenario sources: CommonRoad recordings, synthetic and naturalistic generators, verification, sets."""
