"""Shared plumbing of the AF mirror system: loopback DDS, node start-up, topic names, processes, the af CLI."""
