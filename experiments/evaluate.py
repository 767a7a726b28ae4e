"""`python -m experiments.evaluate`: see irm_nav/tools/evaluate.py, or `--help`."""

import sys

from irm_nav.tools.evaluate import main

if __name__ == "__main__":
    main(sys.argv[1:])
