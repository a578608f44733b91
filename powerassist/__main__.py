"""``python -m powerassist`` is the ``powerassist`` command."""

import sys

from powerassist.app.cli import main

sys.exit(main())
