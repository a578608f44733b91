"""The applications on top of the library: the ``powerassist`` CLI and the report."""
