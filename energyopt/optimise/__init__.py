"""Optimisers, one module per decision kind (limits, sequence, timing, trajectory), one result format."""
