"""``python -m pf_gym`` = the ``pf-gym`` command line."""

import sys

from .cli import main

sys.exit(main())
