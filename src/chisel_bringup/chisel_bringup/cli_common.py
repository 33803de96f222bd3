"""What every ``chisel`` subcommand module shares: the user-error type and output checks.

A module of its own so that ``python -m chisel_bringup.cli`` (where ``cli`` is
``__main__``) and the subcommand modules raise and catch the same class.
"""

from pathlib import Path

__all__ = ['UserError', 'require_empty_dir']


class UserError(Exception):
    """A problem with the user's input; printed as one line, exit code 2."""


def require_empty_dir(path):
    """Return ``path`` as a Path; raise :class:`UserError` if it holds anything."""
    path = Path(path)
    if path.exists() and any(path.iterdir()):
        raise UserError(f'{path} exists and is not empty (choose another --out or remove it)')
    return path
