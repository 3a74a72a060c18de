"""The command line as a user meets it, for the tests: a real process, and the one-line error of a mistake."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

# Root reads and writes everything; without these two capabilities it meets file permissions like any user.
NO_OVERRIDE = ["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--inh-caps=-dac_override,-dac_read_search"]


def upright(
    *args: str, env: dict[str, str] | None = None, cwd: Path | None = None, obey_permissions: bool = False
) -> subprocess.CompletedProcess[str]:
    """Run ``upright ARGS`` in a fresh interpreter; ``obey_permissions`` drops root's permission override. Without
    ``cwd`` it runs in an empty temporary folder, so that the default outputs (``runs/``, ``sweeps/``) of a user's
    own runs in the checkout (``make demo`` writes ``runs/wall``) neither change what a test sees nor get written."""
    prefix = NO_OVERRIDE if obey_permissions and os.geteuid() == 0 else []
    with tempfile.TemporaryDirectory() as empty:
        return subprocess.run(
            [*prefix, sys.executable, "-m", "upright.cli", *args],
            capture_output=True,
            text=True,
            env={**os.environ, **(env or {})},
            cwd=cwd or empty,
            timeout=600,
        )


def one_line_error(result: subprocess.CompletedProcess[str], pattern: str) -> None:
    """A user mistake: exit 2, no traceback, one line ``upright: error: ...`` that contains ``pattern``."""
    assert "Traceback" not in result.stderr, result.stderr
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("upright: error: "), result.stderr
    assert pattern in lines[0], lines[0]


def sigint_as_from_a_terminal() -> None:
    """``preexec_fn`` of a child process that a test interrupts with SIGINT: its default disposition, as under
    a terminal, also when the tests themselves run in the background, where the shell starts them with SIGINT
    ignored (a child then inherits that, and Python keeps ignoring it: the interrupt would never arrive)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
