"""Learners: the case-based learner (the paper's model) and its baselines.

``LEARNERS`` maps a registry name to ``(LearnerClass, ConfigDataclass)``;
``make_learner`` builds one from a plain config dict (as scenario files give it).
"""

from __future__ import annotations

from navbot.learners.base import Learner, config_from_dict
from navbot.learners.case_based import CaseBasedConfig, CaseBasedLearner
from navbot.learners.hedger import Hedger, HedgerConfig
from navbot.learners.sarsa_lambda import SarsaLambda, SarsaLambdaConfig
from navbot.learners.tabular import TabularConfig, TabularQ
from navbot.learners.tile_coding import TileCodingConfig, TileCodingSarsa

__all__ = ["Learner", "LEARNERS", "make_learner"]

LEARNERS: dict[str, tuple[type, type]] = {
    "tabular": (TabularQ, TabularConfig),
    "case-based": (CaseBasedLearner, CaseBasedConfig),
    "hedger": (Hedger, HedgerConfig),
    "sarsa-lambda": (SarsaLambda, SarsaLambdaConfig),
    "tile-coding": (TileCodingSarsa, TileCodingConfig),
}


def make_learner(name: str, observation_space, action_space, config: dict | None, seed: int):
    """Build learner ``name`` with ``config`` (unknown keys raise, naming them)."""
    if name not in LEARNERS:
        raise ValueError(f"unknown learner {name!r}; expected one of {sorted(LEARNERS)}")
    cls, cfg_cls = LEARNERS[name]
    cfg = config_from_dict(cfg_cls, config, where=f"learner {name!r} config")
    return cls(observation_space, action_space, cfg, seed)
