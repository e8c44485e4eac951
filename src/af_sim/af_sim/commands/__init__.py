"""``af`` subcommands provided by af_sim."""
