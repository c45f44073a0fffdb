"""Scoring against human segmentations: the benchmark's metrics and runner."""
