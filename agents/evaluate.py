"""``python -m agents.evaluate``: the evaluation command line, and the evaluation API under
its historical name. The code lives in the :mod:`agents.evaluation` package (episodes,
statistics, report, plots, sweep, command line); this module re-exports its public names.
"""

import sys

from .evaluation import *  # noqa: F403  (the package's public API, listed in its __all__)
from .evaluation import (
    __all__,  # noqa: F401
    main,
)

if __name__ == "__main__":
    sys.exit(main())
