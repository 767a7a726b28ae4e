"""`python -m experiments.time_to_result`: see irm_nav/tools/time_to_result.py, or `--help`."""

import sys

from irm_nav.tools.time_to_result import main

if __name__ == "__main__":
    main(sys.argv[1:])
