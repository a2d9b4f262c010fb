"""The sweep: its typed config, cells and their specs, the driver that runs them, timing."""
