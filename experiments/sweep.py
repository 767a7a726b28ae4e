"""`python -m experiments.sweep`: see irm_nav/tools/sweep.py, or `--help`."""

import sys

from irm_nav.tools.sweep import main

if __name__ == "__main__":
    main(sys.argv[1:])
