"""Simulation: the compiled closed-loop step, its batched lane-parallel form, the run, its results, the fast tier."""
