"""One module per ``rac`` command: ``add_parser(sub)`` and ``run(args)``."""

from . import bench, franka, info, reproduce, simulate, view

#: the commands, in the order ``rac --help`` lists them
COMMANDS = (info, reproduce, simulate, view, franka, bench)
