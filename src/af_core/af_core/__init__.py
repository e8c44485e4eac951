"""Shared plumbing of the AF mirror system: loopback DDS, node start-up, topics, processes, af CLI."""
