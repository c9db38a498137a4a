"""Re-export of :mod:`agents.variants`, the variant registry (its old home)."""
from ..variants import *  # noqa: F403
