"""Small C kernels built on first use with the system C compiler and loaded with ctypes (the SDF kernel of the
geometry library, the shape-matching kernel of the simulation).

The shared object goes to ``$DEEPBUILDER_CACHE`` (default ``~/.cache/deepbuilder``), named by the hash of the
source, the flags and the CPU model, so that a change (or a cache moved to another CPU: ``-march=native``)
rebuilds; it is written to a temporary file and renamed, so that concurrent builders never load half a file. No
compiler, or a failed build: :func:`build_and_load` returns None with a warning and the caller takes its numpy path.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

logger = logging.getLogger(__name__)

FLAGS = ("-O3", "-march=native", "-fPIC", "-shared")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line
    except OSError:
        pass
    return platform.machine()


def cache_dir() -> Path:
    return Path(os.environ.get("DEEPBUILDER_CACHE", Path.home() / ".cache" / "deepbuilder"))


def build_and_load(source: Path, flags: tuple[str, ...] = FLAGS) -> ctypes.CDLL | None:
    """``source`` compiled with ``flags`` into the cache (unless there already) and loaded; None without a
    working C compiler."""
    text = source.read_bytes()
    key = hashlib.sha256(text + " ".join(flags).encode() + cpu_model().encode()).hexdigest()[:16]
    target = cache_dir() / f"{source.stem}_{key}.so"
    if not target.exists():
        compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
        if compiler is None:
            logger.warning("no C compiler: %s runs on its slower numpy path", source.name)
            return None
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            out = Path(tmp) / target.name
            cmd = [compiler, *flags, "-o", str(out), str(source), "-lm"]
            done = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if done.returncode != 0:
                logger.warning("building %s failed (%s): numpy path", source.name, done.stderr.strip()[:500])
                return None
            os.replace(out, target)  # atomic: concurrent builders cannot see a half-written file
    return ctypes.CDLL(str(target))
