"""One module per `prehension` subcommand; each defines configure(parser) and run(args)."""
