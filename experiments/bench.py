"""`python -m experiments.bench`: see irm_nav/tools/bench.py, or `--help`."""

import sys

from irm_nav.tools.bench import main

if __name__ == "__main__":
    main(sys.argv[1:])
