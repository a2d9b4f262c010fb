"""One module per `activepusher` subcommand; each exposes `register(subparsers)`."""
