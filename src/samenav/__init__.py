"""samenav: State-Adaptive Mixture of Experts for generic language-guided visual navigation."""

__version__ = "0.1.0"
