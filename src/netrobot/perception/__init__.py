"""Ceiling depth sensing: per-sensor person detection and multi-sensor tracking (pure cores)."""
