"""The ``rig`` command: its entry point (:mod:`scripts.cli.main`) and one module per subcommand.

Each ``cmd_*`` module is thin: parse the arguments, call a run engine, print, write.  May
import the run engines (``scripts``) and everything below them; nothing imports this package.
"""
