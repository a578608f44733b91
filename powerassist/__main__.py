"""``python -m powerassist`` is the ``powerassist`` command."""

import sys

from powerassist.cli import main

sys.exit(main())
