"""Command-line entry points (argparse, ``--help``): generate, train, evaluate, reproduce, demo."""
