"""Moved to :mod:`jacquard_cl_gen.fileio` (the ground floor); kept so that older imports work."""
from ..fileio import (DEFAULT_LIMIT, SIZE_LIMITS, check_regular, file_kind, not_regular,  # noqa: F401
                      read_regular_file, read_regular_text)

__all__ = ["SIZE_LIMITS", "DEFAULT_LIMIT", "file_kind", "not_regular", "check_regular",
           "read_regular_file", "read_regular_text"]
