"""Foxglove live view and layouts for the theodolite servo graph."""
