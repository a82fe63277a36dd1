"""Simulation: one controller tick and one plant step on (B, n) arrays, the continuous,
sampled and batched drivers over them, and the Run they return."""
