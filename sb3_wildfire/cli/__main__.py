"""``python -m sb3_wildfire.cli``: the ``sb3-wildfire`` command."""

import sys

from sb3_wildfire.cli import main

if __name__ == "__main__":
    sys.exit(main())
