"""The rl-zoo3 hyperparameter files of every algorithm, shipped as package data (``sb3_wildfire.zoo.config_file``)."""
