"""``python -m pf_gym`` = the ``pf-gym`` command line."""

import sys

from pf_gym.cli import main

sys.exit(main())
