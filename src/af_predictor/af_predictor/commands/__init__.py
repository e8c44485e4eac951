"""``af`` subcommands of the predictor: ``af train`` and ``af eval``."""
