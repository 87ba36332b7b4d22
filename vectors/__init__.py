"""HDL test-vector sets: write, read and check (contract 2 of docs/architecture.md).

A vector set is a directory holding ``manifest.json`` (schema ``visinav-vectors/1``) and one
``<port>.hex`` file per port. ``golden/`` holds the committed regression sets.
"""

from .format import (
    SCHEMA, Port, VectorSet, VectorError, write_vector_set, read_vector_set, port_from_array,
)
from .check import CheckResult, check_vector_set

__all__ = [
    "SCHEMA", "Port", "VectorSet", "VectorError", "write_vector_set", "read_vector_set",
    "port_from_array", "CheckResult", "check_vector_set",
]
