"""Subcommands of the ``sb3-mapf`` CLI, one module each (see :mod:`sb3_mapf.cli`)."""
