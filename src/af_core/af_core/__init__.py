"""Shared plumbing of the AF mirror system: the loopback DDS profile, node start-up and shut-down, topic names, and the af command line."""
