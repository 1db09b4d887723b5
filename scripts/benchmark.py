#!/usr/bin/env python
"""Print controller-step timings (RPR, Panda), RNEA as a yardstick, and the
simulator's real-time factor on the paper's run. Same as `rac bench`."""

import sys

from rac.bench import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
