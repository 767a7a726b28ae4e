"""`python -m experiments.show_scene`: see irm_nav/tools/show_scene.py, or `--help`."""

import sys

from irm_nav.tools.show_scene import main

if __name__ == "__main__":
    main(sys.argv[1:])
