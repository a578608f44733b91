"""Linearization of Drake diagrams (native or FMU) and the stability tools that use it."""
