"""The SCENARIO argument of the CLI: a path, or the paper scenario when omitted."""

from __future__ import annotations

from pathlib import Path

from ltl_coord_cli.errors import CliError


def load_scenario_arg(path_text: str | None):
    """Load the scenario named on the command line (default: scenarios/paper.yaml).

    A validation error becomes a CliError naming the key, so the CLI prints it without a traceback.
    """
    from ltl_coord_core.scenario import ScenarioError, default_scenario_path, load_scenario

    path = Path(path_text) if path_text else default_scenario_path()
    try:
        return load_scenario(path)
    except ScenarioError as exc:
        raise CliError(str(exc)) from None
