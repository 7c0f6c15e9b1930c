"""What every `auv-sandbox` command shares: the bad-input error (exit code 2, a message
that names the problem, no traceback) and loading a scenario by name or path."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from planner.contract.scenario import Scenario

EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """Bad input from the user; printed without a traceback, exit code 2."""


def load(name: str) -> Scenario:
    """A bundled scenario by name or a file by path; a bad one is a UsageError."""
    from planner.contract.scenario import ScenarioError, load_scenario  # on first use: startup time

    try:
        return load_scenario(name)
    except ScenarioError as exc:
        raise UsageError("\n".join(exc.errors)) from None
