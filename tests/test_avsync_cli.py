"""``python -m studio.avsync --json`` prints only JSON on stdout: what the studio, the sound server
and the browser print on the way goes to stderr."""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_stdout_to_stderr_moves_python_and_child_process_output():
    # viser's banner (a Python print) and a child process writing to fd 1 (as parec and chromium
    # do) inside the block; only what is printed after it reaches stdout
    code = textwrap.dedent("""
        import json, subprocess, sys
        from studio.avsync import stdout_to_stderr
        with stdout_to_stderr():
            print("banner: http://127.0.0.1:8080")
            subprocess.run([sys.executable, "-c", "print('a child process talking')"], check=True)
        print(json.dumps({"offset_ms_median": 21.0}))
    """)
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == {"offset_ms_median": 21.0}
    assert "banner" in r.stderr and "a child process talking" in r.stderr


def test_bad_seconds_are_refused_with_a_message():
    r = subprocess.run([sys.executable, "-m", "studio.avsync", "--json", "--seconds", "0"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--seconds 0" in r.stderr and r.stdout == ""
