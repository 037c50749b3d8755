"""Batch closed-loop simulator, scenarios, PSO tuning, plant identification and loop
analysis for the theodolite servo, and the tuner node."""
