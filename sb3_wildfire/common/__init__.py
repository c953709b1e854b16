"""Helpers shared by every layer of the package: argument validation and atomic file writes."""

from sb3_wildfire.common.files import atomic_write, write_json
from sb3_wildfire.common.validation import check_bool, check_choice, check_float, check_int, check_seed

__all__ = ["atomic_write", "check_bool", "check_choice", "check_float", "check_int", "check_seed", "write_json"]
