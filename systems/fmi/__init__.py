"""FMUs as Drake systems: Model Exchange and Co-Simulation wrappers over fmpy, FMI 2.0 and 3.0."""
