"""The FSPAC door apparatus: parameters, linkage kinematics, the plant (native or FMU), drive,
encoder and the user inputs (hanging weight, hand contact)."""
