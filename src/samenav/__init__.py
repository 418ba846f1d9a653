"""samenav: State-Adaptive Mixture of Experts for generic language-guided visual navigation."""

from pathlib import Path

__version__ = "0.1.0"

# The Hydra configs: conf/ at the top of the repository, shipped inside the package as samenav/conf (a link in the
# checkout, a folder in a wheel), so an editable and a wheel install find them at the same place.
CONF_DIR: Path = Path(__file__).resolve().parent / "conf"
