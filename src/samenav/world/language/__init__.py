"""Instruction generators, one per granularity, over the shared path ``describe`` facts and ``phrases``."""
