"""``python -m hrnav_env.paper``: see :mod:`hrnav_env.paper.report`."""

from .report import main

if __name__ == "__main__":
    raise SystemExit(main())
