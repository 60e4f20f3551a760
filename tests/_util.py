"""Small helpers shared by the studio tests."""
import socket
import time

# The tests' Chromium runs at this lower CPU priority (studio.browser.launch): a software-rendered
# page on 2 cores would otherwise starve the studio it shows, which a GPU browser does not.
BROWSER_NICE = 10


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(cond, timeout: float = 5.0, step: float = 0.05) -> bool:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(step)
    return False
