"""The SAME policy: DUET dual-scale graph transformer with State-Adaptive Mixture of Experts.

Public API (see ``docs/architecture.md``):

* ``SAMEPolicy`` (``encode_text`` -> ``encode_panorama`` -> ``navigate``); ``build_policy(model, moe=...)``, the one
  way to build it, from a preset name or a config node (``samenav.models.config``);
* MoE parts: ``MoEConfig``, ``Router``, ``MoELinear``, ``MoEFFN``, ``RoutingFeature``, ``balance_loss``;
  the declarations ``ROUTINGS`` (``RoutingSpec``: what each routing reads) and ``POSITIONS`` (``PositionSpec``:
  what each MoE position replaces);
* weights: ``load_bert_weights``, ``load_checkpoint`` (DUET / ScaleVLN / SAME / samenav), ``load_policy``,
  ``export_duet_state_dict``, ``LoadReport``, ``CheckpointShapeError``;
* ``count_parameters``;
* the tensor contracts of ``inputs``.
"""

from .config import build_policy
from .inputs import (
    NavInputs,
    NavOutput,
    PanoramaInputs,
    PanoramaState,
    RoutingInfo,
    TextInputs,
    TextState,
    masked_mean,
)
from .moe import POSITIONS, MoEConfig, MoEFFN, MoELinear, PositionSpec, Router, balance_loss
from .policy import SAMEPolicy, dynamic_fusion
from .routing import ROUTINGS, RoutingFeature, RoutingSpec
from .weights import (
    CheckpointShapeError,
    LoadReport,
    export_duet_state_dict,
    load_bert_weights,
    load_checkpoint,
    load_policy,
    save_policy,
)


def __getattr__(name: str) -> object:
    """``ParamCount`` / ``count_parameters`` load lazily, so ``python -m samenav.models.params`` runs cleanly."""
    if name in ("ParamCount", "count_parameters"):
        from . import params

        return getattr(params, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "POSITIONS",
    "ROUTINGS",
    "CheckpointShapeError",
    "LoadReport",
    "MoEConfig",
    "MoEFFN",
    "MoELinear",
    "NavInputs",
    "NavOutput",
    "PanoramaInputs",
    "PanoramaState",
    "ParamCount",
    "PositionSpec",
    "Router",
    "RoutingFeature",
    "RoutingInfo",
    "RoutingSpec",
    "SAMEPolicy",
    "TextInputs",
    "TextState",
    "balance_loss",
    "build_policy",
    "count_parameters",
    "dynamic_fusion",
    "export_duet_state_dict",
    "load_bert_weights",
    "load_checkpoint",
    "load_policy",
    "masked_mean",
    "save_policy",
]
