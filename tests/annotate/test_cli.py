"""``centerloc3d annotate`` on the command line: defaults, errors, and a real server process on 127.0.0.1."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import urllib.request
from pathlib import Path

from centerloc3d.cli import build_parser, main

REPO = Path(__file__).parents[2]


def test_defaults_are_local():
    args = build_parser().parse_args(["annotate", "ROOT"])
    assert (args.host, args.port, args.checkpoint) == ("127.0.0.1", 8000, None)


def test_errors_are_one_line(tmp_path, capsys):
    assert main(["annotate", str(tmp_path / "missing")]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert main(["annotate", str(tmp_path), "--checkpoint", str(tmp_path / "none.pt")]) == 2
    assert "--checkpoint" in capsys.readouterr().err


def test_the_command_serves_the_folder_on_loopback(root_copy):
    proc = subprocess.Popen([sys.executable, "-m", "centerloc3d.cli", "annotate", str(root_copy), "--port", "0"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        match = re.search(r"4 frame\(s\) of .* at (http://127\.0\.0\.1:(\d+)/)", line)
        assert match, (line, proc.stderr.read() if proc.poll() is not None else "")
        with urllib.request.urlopen(match.group(1) + "api/info", timeout=30) as r:
            assert r.status == 200 and b'"frames"' in r.read()
        if shutil.which("ss"):  # iproute2: the listening socket is on 127.0.0.1 only
            out = subprocess.run(["ss", "-ltnH", f"sport = :{match.group(2)}"], capture_output=True, text=True).stdout
            assert out.split()[3] == f"127.0.0.1:{match.group(2)}", out
    finally:
        proc.terminate()
        proc.wait(timeout=30)
