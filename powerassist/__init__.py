"""powerassist: Modelica-style co-simulation of power-assist robots with Drake.

Sub-packages
------------
powerassist.systems
    Drake systems and the plain numpy math they call (redundancy resolvers, kinematics).
powerassist.diagrams
    Factories that compose the systems into Drake diagrams.
powerassist.studies
    Scripts that reproduce the documents' figures and tables (``powerassist studies``).
powerassist.fmus
    Sources of the project's own FMUs.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("powerassist")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["__version__", "linearize"]


def __getattr__(name):  # lazy: importing powerassist does not import pydrake
    if name == "linearize":
        from powerassist.analysis.linearization import linearize

        return linearize
    raise AttributeError(f"module 'powerassist' has no attribute {name!r}")
