"""``af`` subcommands of the experiment: ``af experiment`` and ``af report``."""
