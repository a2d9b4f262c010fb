"""Where work runs: backends (in-process, Ray), the worker pool, the thin actors."""
