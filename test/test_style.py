"""Style of the whole workspace: flake8 (PEP 8, 99 columns) and pydocstyle (numpy).

The equivalent of ament_flake8 and ament_pep257 in every package, run once over
the tree with the settings in setup.cfg.
"""

import subprocess
import sys
from pathlib import Path

WORKSPACE = Path(__file__).resolve().parents[1]


def _run(*args):
    return subprocess.run([sys.executable, '-m', *args], cwd=WORKSPACE, capture_output=True,
                          text=True, timeout=300)


def test_flake8():
    result = _run('flake8', 'src', 'test', 'docs')
    assert result.returncode == 0, result.stdout + result.stderr


def test_pydocstyle():
    result = _run('pydocstyle', 'src')
    assert result.returncode == 0, result.stdout + result.stderr
