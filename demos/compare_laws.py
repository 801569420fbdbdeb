"""Compare the error laws on one tumbling-satellite scenario and print the table.

    python demos/compare_laws.py --robot panda --axis z --rate 0.5 --duration 100 --out /tmp/cmp

The same as ``armservo compare``: each law (two at a time, one worker process each) on the same
seeded scenario; a Markdown table of the final pose error modulo spin, the convergence time, the
camera and joint speeds over the last revolution and the final status. With ``--out DIR`` it also
writes ``comparison.png``, ``comparison.md`` and ``comparison.json`` there. A bad option prints
one line on stderr and exits with status 2.
"""

from __future__ import annotations

import sys

from armservo.cli import main

if __name__ == "__main__":
    sys.exit(main(["compare", *sys.argv[1:]]))
