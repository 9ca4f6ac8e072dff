"""Set-up: the CPU build of torch comes from PyTorch's CPU index when that answers, else the pin."""

import functools
import http.server
import socket
import subprocess
import sys
import threading
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "install_torch.py"


def dry_run(index: str) -> str:
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--index", index, "--dry-run"],
        capture_output=True,
        text=True,
        check=True,
    )
    return result.stdout.strip()


def test_a_reachable_cpu_index_is_used_as_an_extra_index(tmp_path):
    (tmp_path / "torch").mkdir()
    (tmp_path / "torch" / "index.html").write_text("<html></html>")
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        index = f"http://127.0.0.1:{server.server_address[1]}"
        assert dry_run(index).endswith(f"pip install --quiet torch==2.13.0 --extra-index-url {index}")
    finally:
        server.shutdown()


def test_an_unreachable_index_falls_back_to_the_pin_alone():
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    assert dry_run(f"http://127.0.0.1:{port}").endswith("pip install --quiet torch==2.13.0")
