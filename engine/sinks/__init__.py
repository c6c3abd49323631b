"""Sinks: what results are turned into (reports, rerun recordings)."""
