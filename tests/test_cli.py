"""The console command: --version and --help work."""

import subprocess
import sys

from spcoae_torch import __version__
from spcoae_torch.cli import main


def test_version(capsys):
    try:
        main(["--version"])
    except SystemExit as stop:
        assert stop.code == 0
    assert __version__ in capsys.readouterr().out


def test_help_runs_as_a_module():
    result = subprocess.run(
        [sys.executable, "-m", "spcoae_torch.cli", "--help"], capture_output=True, text=True
    )
    assert result.returncode == 0 and "spcoae" in result.stdout
