"""Periodic orbits: batched shooting with Floquet multipliers, and continuation in speed."""
