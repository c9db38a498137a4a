"""hrnav_env: human-robot crossing-point uncertainty, as math and as a Gymnasium environment.

``import hrnav_env`` is cheap: it loads the numpy core and registers the environment ids;
pymunk, pygame and torch are imported only by the parts that need them.
"""

from .core import (
    CrossingEstimate,
    crossing_point,
    estimate_crossing,
)

__version__ = "0.1.0"

__all__ = [
    "CrossingEstimate",
    "__version__",
    "crossing_point",
    "estimate_crossing",
]
