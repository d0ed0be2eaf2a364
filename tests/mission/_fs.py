"""File-system helpers of the tests: a folder this process cannot write to."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path


def make_unwritable(path: Path) -> bool:
    """Make ``path`` unwritable for this process (chmod; as root, whom chmod does not
    stop, ``chattr +i``); False if neither works here."""
    os.chmod(path, 0o555)
    probe = path / ".probe" if path.is_dir() else None
    try:
        if probe is None:
            with open(path, "a"):
                pass
        else:
            probe.write_text("x")
            probe.unlink()
    except OSError:
        return True
    os.chmod(path, 0o755)
    if shutil.which("chattr") and subprocess.run(["chattr", "+i", str(path)], capture_output=True,
                                                 check=False).returncode == 0:
        return True
    return False


def make_writable(path: Path) -> None:
    """Undo :func:`make_unwritable`."""
    if shutil.which("chattr"):
        subprocess.run(["chattr", "-i", str(path)], capture_output=True, check=False)
    os.chmod(path, 0o755)
