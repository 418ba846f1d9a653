"""VLN pretraining of the dense DUET backbone (DUET / ScaleVLN's proxy tasks MLM, MRC, SAP, OG).

``python -m samenav.pretrain`` (``docs/pretraining.md``) writes a samenav policy checkpoint that
``python -m samenav.train init_from=...`` fine-tunes.
"""

from samenav.pretrain.tasks import PROXY_TASKS

__all__ = ["PROXY_TASKS"]
