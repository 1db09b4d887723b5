"""One module per ``rac`` command: ``add_parser(sub)`` and ``run(args)``."""

from . import bench, franka, info, reproduce, run, simulate, sweep, view

#: the commands, in the order ``rac --help`` lists them
COMMANDS = (info, reproduce, simulate, run, sweep, view, franka, bench)
