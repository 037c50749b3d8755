"""ADRC (TD, ESO, NLSEF) and NTSM control laws for the theodolite servo, and the 1 kHz
controller node."""
