"""``python -m sb3_wildfire.zoo SCRIPT ...``: one of rl-zoo3's scripts, with the env and our algorithms registered."""

from sb3_wildfire.zoo import main

main()
