"""``python -m armservo``."""

import sys

from armservo.cli import main

sys.exit(main())
