"""The run errors (:mod:`samenav.errors`, the lowest layer, where data, sim and agent can raise them too), under the
name the entry points and tests have always imported them by."""

from samenav.errors import *  # noqa: F403
from samenav.errors import __all__  # noqa: F401
