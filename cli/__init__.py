"""prehension: the command-line entry point that starts every role."""
