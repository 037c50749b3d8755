"""Batch closed-loop simulator, PSO tuning, MCAP recording and bag tools for the
theodolite servo, and the tuner node."""
