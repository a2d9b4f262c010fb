"""Spreading work over Ray and recording it in MLflow; composes `components`."""

__version__ = "0.1.0"
