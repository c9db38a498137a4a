"""Seed ranges of the agents: training below :data:`EVAL_SEED_START`, evaluation from it.

Kept in a module of its own (no imports) so that training (:mod:`agents.ppo`) and
evaluation (:mod:`agents.evaluation`) both read it without importing each other.
"""

#: First evaluation seed: episode ``i`` uses ``EVAL_SEED_START + i``. Training and tuning
#: use seeds below this.
EVAL_SEED_START = 1_000_000
