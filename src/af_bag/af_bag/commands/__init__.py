"""``af`` subcommands of af_bag: record, replay, bag (info, repair)."""
