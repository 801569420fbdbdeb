"""The live demo as a script: ``python demos/tumbling_satellite.py [options]``.

The same function, options and exit statuses as ``armservo demo`` (see ``--help``): a Panda
servoes toward the satellite mock-up spinning at 0.5 rad/s, live in meshcat (the URL is
printed), with a progress line per simulated second and a final summary.
"""

import sys

from armservo.demo import main

if __name__ == "__main__":
    sys.exit(main(prog="tumbling_satellite.py"))
