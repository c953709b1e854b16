"""``python -m sb3_wildfire.bench``: the deprecated entry point of version 0.1, now ``sb3-wildfire bench``."""

import sys
import warnings

from sb3_wildfire.cli import main

if __name__ == "__main__":
    warnings.warn("python -m sb3_wildfire.bench is deprecated: run sb3-wildfire bench", DeprecationWarning, stacklevel=1)
    sys.exit(main(["bench", *sys.argv[1:]]))
