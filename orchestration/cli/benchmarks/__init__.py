"""One module per `activepusher bench TARGET`; each exposes `register(subparsers)`.

Benchmarks report speed as ratios against a baseline measured in the same process, never as
absolute pass/fail thresholds.
"""
