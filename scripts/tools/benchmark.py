#!/usr/bin/env python
"""Print controller timings (RPR, Panda position and pose, UR5; Python and native step) next
to one Pinocchio rnea call, and the simulator's real-time factor on the paper's run
(default solver and rk4). Same as `rac bench`."""

import sys

from rac.experiments.bench import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
