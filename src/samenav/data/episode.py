"""The Episode type (:mod:`samenav.episode`, a core type below sim and metrics) and the registry's task names, where
readers, tests and scripts have always imported them."""

from samenav.episode import Episode
from samenav.tasks import CONTINUOUS_TASKS, SPLITS, TASK_IDS, TASKS, task_id

__all__ = ["CONTINUOUS_TASKS", "SPLITS", "TASKS", "TASK_IDS", "Episode", "task_id"]
