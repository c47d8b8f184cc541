"""Static checks (issue 18 item 7): ruff with the repository's ruff.toml, clean over the code and the tests."""
import os
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_ruff_finds_nothing():
    out = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--output-format', 'concise', 'gear_model',
                          'gear_bench', 'test', 'scripts', 'docs/examples', 'launch', 'setup.py'],
                         capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
