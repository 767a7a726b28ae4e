"""`python -m experiments.tune_dwa`: see irm_nav/tools/tune_dwa.py, or `--help`."""

import sys

from irm_nav.tools.tune_dwa import main

if __name__ == "__main__":
    main(sys.argv[1:])
