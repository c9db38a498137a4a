"""``python -m hrnav_env.calibration``: the calibration study (see :mod:`.report`)."""

import sys

from .report import main

sys.exit(main())
