"""``python -m filmplan``: the same as the ``filmplan`` command."""

import sys

from filmplan.cli import main

sys.exit(main())
