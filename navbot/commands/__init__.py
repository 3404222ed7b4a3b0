"""Subcommands of the ``navbot`` CLI, one module each."""
