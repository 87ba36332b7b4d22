"""Tests that need an external tool: skipped with one reason where it is absent, a failure under
CI (``CI`` set), whose ``.ci/run`` installs every tool, so CI never skips them."""

import os

import pytest


def require_tool(present: bool, missing: str, install: str) -> None:
    """Call at module level: ``missing`` names the tool, ``install`` how to get it."""
    if present:
        return
    if os.environ.get("CI"):
        pytest.fail(f"{missing} is not installed on this CI machine (.ci/run installs it)", pytrace=False)
    pytest.skip(f"{missing} not installed ({install})", allow_module_level=True)
