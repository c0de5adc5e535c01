"""Running a command with its stderr on a pseudo-terminal, as a user's shell would: what a
progress bar draws there (POSIX only; the tests that use it skip elsewhere)."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Mapping, Sequence


def run_on_terminal(cmd: Sequence[str], env: Mapping[str, str] | None = None,
                    timeout: float = 120) -> tuple[int, bytes]:
    """Run ``cmd`` with stderr on a terminal of 24 x 100 (tqdm draws nothing 0 wide), stdin
    and stdout on /dev/null; its return code and all it showed on the terminal."""
    import fcntl
    import pty
    import struct
    import termios

    main_fd, child = pty.openpty()
    fcntl.ioctl(child, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    proc = subprocess.Popen(list(cmd), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=child, env=env)
    os.close(child)
    shown = b""
    while True:
        try:
            chunk = os.read(main_fd, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        shown += chunk
    os.close(main_fd)
    return proc.wait(timeout=timeout), shown
