"""Install the pinned CPU build of torch into the running interpreter's environment.

    python scripts/install_torch.py [--index URL] [--dry-run]

PyPI's plain ``torch`` is a CUDA build of several GB; PyTorch's CPU wheel index has the
CPU build. When that index answers, pip is pointed at it as an extra index; when it does
not (a machine without internet access but with a local CPU wheel), the pin alone is
installed. ``--dry-run`` prints the pip command instead of running it.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import urllib.error
import urllib.request

TORCH = "torch==2.13.0"
CPU_INDEX = "https://download.pytorch.org/whl/cpu"


def reachable(index: str, timeout_s: float = 5.0) -> bool:
    try:
        with urllib.request.urlopen(f"{index.rstrip('/')}/torch/", timeout=timeout_s):
            return True
    except (urllib.error.URLError, OSError, ValueError):
        return False


def pip_command(index: str) -> list[str]:
    command = [sys.executable, "-m", "pip", "install", "--quiet", TORCH]
    return command + ["--extra-index-url", index] if reachable(index) else command


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--index", default=CPU_INDEX, help="PyTorch's CPU wheel index")
    parser.add_argument("--dry-run", action="store_true", help="print the pip command, do not run it")
    args = parser.parse_args()
    command = pip_command(args.index)
    if args.dry_run:
        print(" ".join(command))
        return
    sys.exit(subprocess.call(command))


if __name__ == "__main__":
    main()
