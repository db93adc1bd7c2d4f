"""``python -m pff_ros.cli``: the ``pff`` command."""

import sys

from . import main

sys.exit(main())
