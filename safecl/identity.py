"""A run's identity: which fields of a :class:`~safecl.config.TrainConfig` name the run.

Two configs with the same :func:`config_hash` are the same run: the run cache (one folder per
hash), the grids and resume rely on it. Some fields do not take part: the
:data:`SPEED_FIELDS` choose how the same maths is computed, the :data:`LOGGING_FIELDS` add
outputs, and a field added after runs were cached leaves the hash alone at the value that
behaves as before (:data:`VALUES_BEFORE_FIELD`), so that those runs keep their names. The
fields of :data:`INERT_IN_FIRST_VISIT` do take part, but cannot change a run before its first
task visit ends, which is what lets a run be forked into another config
(:mod:`safecl.grid.fork`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import TYPE_CHECKING, Any, Mapping

from safecl.algorithms import uses_ewc, uses_trust_region

if TYPE_CHECKING:
    from safecl.config import TrainConfig

SPEED_FIELDS = ("compute_backend", "processes")
"""Fields that change how fast a run is computed, not its maths: not part of the cache key."""

LOGGING_FIELDS = ("tensorboard", "keep_checkpoint")
"""Fields that add outputs to a run folder without changing its results: not part of the key."""

INERT_IN_FIRST_VISIT = ("ewc_anchor", "ewc_params", "obs_normalizer")
"""Fields that change nothing before a run's first task visit ends: the EWC memory is empty until
the agent consolidates, at the visit's last epoch after that epoch's update, and the normaliser
learns the same throughout the first visit whatever ``obs_normalizer`` says. Runs that differ
in them only share their first ``epochs_per_task`` epochs bit for bit."""

CHANGE_THE_FIRST_CONSOLIDATION = ("ewc_learned_return", "ewc_fisher")
"""Fields that change nothing before the first consolidation, at the end of the first visit's last
epoch, but may change that one (whether it happens; the Fisher it stores): runs that differ in
them share the epochs before that epoch."""

EWC_FIELDS = ("ewc_anchor", "ewc_params", "ewc_learned_return", "ewc_fisher")
"""Fields that only an algorithm with EWC reads: left out of the key of one without it."""

KEYED_ALWAYS: tuple[str, ...] = (
    "robot", "algo", "seed", "fault_model", "tasks", "steps_per_task", "max_episode_steps",
    "num_envs", "steps_per_epoch", "episode_window", "obs_clip", "hidden_sizes", "gamma",
    "gae_lambda", "cost_gae_lambda", "actor_lr", "critic_lr", "anneal_actor_lr", "critic_l2",
    "max_grad_norm", "cost_limit", "clip_ratio", "minibatch_size", "update_iters", "target_kl",
    "ewc_lambda", "cost_beta", "lagrange_init", "lagrange_lr", "trust_region_kl", "cg_iters",
    "cg_damping", "line_search_steps", "line_search_fraction", "trust_region_critic_lr",
    "trust_region_critic_minibatch", "trust_region_critic_iters", "init",
    "trust_region_kl_reduction", "bootstrap_obs", "cost_estimate", "ant_version", "eval_every",
    "eval_episodes", "checkpoint_every", "torch_threads",
)
"""The fields that are part of every key, at any value: those the cached runs were named with.
Every other field is part of the key only where it differs from its default (the rule for a
field added later: give it the default that behaves as before, and every cached run keeps its
name; nothing is listed here or below)."""

VALUES_BEFORE_FIELD: Mapping[str, Any] = {"ewc_anchor": "frozen"}
"""The one field added after runs were cached whose default is not the behaviour from before it
(the authors' live anchors became the default once the frozen ones had run), with that value: at
it the field is left out of the key, as at its default, so those runs keep their names."""


def config_hash(cfg: TrainConfig) -> str:
    """A stable 12-hex-digit hash of the full config, naming the run in the cache.

    The fields of :data:`KEYED_ALWAYS` are part of it at any value; every other field only
    where it differs from its default (from its :data:`VALUES_BEFORE_FIELD` value, for the field
    listed there), so that a field added later whose default behaves as before keeps the hashes,
    and so the cached runs, of existing configs. ``None`` values, the :data:`SPEED_FIELDS` (they
    choose how the same maths is computed: results agree to float rounding, so a run cached by
    one backend serves all) and the :data:`LOGGING_FIELDS` are never part of it; nor are the
    :data:`EWC_FIELDS` for an algorithm without EWC and ``grad_clip`` for a trust-region
    algorithm (where they change nothing).
    """
    defaults = {f.name: f.default for f in dataclasses.fields(cfg)}

    def keyed(name: str, value: Any) -> bool:
        if value is None or name in SPEED_FIELDS or name in LOGGING_FIELDS:
            return False
        return name in KEYED_ALWAYS or value != VALUES_BEFORE_FIELD.get(name, defaults[name])

    values = {k: v for k, v in cfg.to_dict().items() if keyed(k, v)}
    if not uses_ewc(cfg.algo):
        for name in EWC_FIELDS:
            values.pop(name, None)
    if uses_trust_region(cfg.algo):
        values.pop("grad_clip", None)
    text = json.dumps(values, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]
