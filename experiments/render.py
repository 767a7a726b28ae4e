"""`python -m experiments.render`: see irm_nav/tools/render.py, or `--help`."""

import sys

from irm_nav.tools.render import main

if __name__ == "__main__":
    main(sys.argv[1:])
