"""``python -m sb3_wildfire``: the ``sb3-wildfire`` command line."""

import sys

from sb3_wildfire.cli import main

if __name__ == "__main__":
    sys.exit(main())
