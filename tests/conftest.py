"""Fixtures shared by the cross-process tests: the real lcm-gen's Python types, our binary, a private URL.

Everything here uses the real tools from the virtualenv that tools/bootstrap.sh makes; a missing tool is a
failure with the command that fixes it, never a skip.
"""

import itertools
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LCM_FILES = sorted((ROOT / "lcm_types" / "lcm").glob("*.lcm"))
_ports = itertools.count(7700 + (os.getpid() % 50) * 4)


def _tool(name: str) -> str:
    venv_tool = Path(sys.executable).parent / name
    found = str(venv_tool) if venv_tool.exists() else shutil.which(name)
    if not found:
        pytest.fail(f"{name} not found: run tools/bootstrap.sh (it installs the lcm package in .venv)")
    return found


@pytest.fixture(scope="session")
def lcm_gen() -> str:
    """Path of the real lcm-gen."""
    return _tool("lcm-gen")


@pytest.fixture(scope="session")
def lcm_py_types(tmp_path_factory, lcm_gen):
    """The `lookaround` Python package that the real lcm-gen generates from lcm_types/lcm/*.lcm."""
    out = tmp_path_factory.mktemp("lcmgen_py")
    subprocess.run([lcm_gen, "--python", "--ppath", str(out), *map(str, LCM_FILES)], check=True)
    sys.path.insert(0, str(out))
    import lookaround  # generated just above, hence imported here

    return lookaround


@pytest.fixture(scope="session")
def lookaround_bin() -> Path:
    """Our binary, as `cargo test --workspace --all-targets` (run first by tools/test.sh) leaves it."""
    path = Path(os.environ.get("LOOKAROUND_BIN", ROOT / "target" / "debug" / "lookaround"))
    if not path.exists():
        pytest.fail(
            f"{path} missing: run `cargo build -p lookaround` (tools/test.sh does) or set LOOKAROUND_BIN"
        )
    return path


def _fresh_udpm_url() -> str:
    return f"udpm://239.255.76.67:{next(_ports)}?ttl=0&recv_buf_size=8388608"


@pytest.fixture
def udpm_url() -> str:
    """A loopback multicast URL on a port no other test in this run uses, with a receive buffer for frames."""
    return _fresh_udpm_url()


@pytest.fixture(scope="session")
def udpm_urls():
    """For module-scoped fixtures: a function returning a fresh URL as `udpm_url` does."""
    return _fresh_udpm_url
