"""The `activepusher` command: entry point (main), its errors, subcommands, benchmarks."""
