"""Theodolite DC torque motor model (Stribeck friction, stiction, cogging, load) and
the plant node that emulates the servo hardware."""
