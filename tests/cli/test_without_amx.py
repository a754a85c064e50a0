"""scripts/without_amx.sh: a command run as on a CPU without AMX (the Linux permission refused, oneDNN capped)."""
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

from centerloc3d.engine.precision import onednn_bf16

ROOT = Path(__file__).resolve().parents[2]
WRAPPER = ROOT / "scripts" / "without_amx.sh"

SYSCALLS = """
import ctypes, os
libc = ctypes.CDLL(None, use_errno=True)
SYS_arch_prctl, SYS_getpid = 158, 39
ARCH_GET_XCOMP_PERM, ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA = 0x1022, 0x1023, 18
req = libc.syscall(SYS_arch_prctl, ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA)
err = ctypes.get_errno()
perm = ctypes.c_ulong(0)
get = libc.syscall(SYS_arch_prctl, ARCH_GET_XCOMP_PERM, ctypes.byref(perm))
print(req, err, get, perm.value, libc.syscall(SYS_getpid) == os.getpid(), os.environ.get("ONEDNN_MAX_CPU_ISA"))
"""

CONV = """
import sys, torch
dtype = torch.bfloat16 if sys.argv[1] == "bf16" else torch.float32
x = torch.randn(2, 32, 20, 20).to(dtype)
torch.nn.Conv2d(32, 32, 3).to(dtype)(x)
"""


def _run(code: str, wrapped: bool, *args: str, **env) -> str:
    cmd = [sys.executable, "-c", code, *args]
    if wrapped:
        cmd = [str(WRAPPER), *cmd]
    res = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **env}, timeout=300)
    assert res.returncode == 0, res.stderr
    return res.stdout


@pytest.mark.skipif(platform.machine() != "x86_64", reason="AMX and arch_prctl are x86-64's (the system call numbers here too)")
def test_the_amx_permission_is_refused_and_other_system_calls_pass(tmp_path):
    out = _run(SYSCALLS, wrapped=True, TMPDIR=str(tmp_path)).split()
    assert out == ["-1", "1", "0", "3", "True", "AVX512_CORE_VNNI"]  # EPERM; x87 | SSE permitted; getpid passes
    assert list(tmp_path.glob("centerloc3d-no-amx-*.so"))  # compiled on first use, into TMPDIR


def test_onednn_takes_no_amx_kernel(tmp_path):
    # a bfloat16 convolution where oneDNN runs bfloat16 (AVX512 / AMX CPUs), else a float32 one (oneDNN runs that on
    # any x86-64 CPU; AVX2-only CPUs leave bfloat16 to torch's own kernels, and oneDNN would print nothing)
    dtype = "bf16" if onednn_bf16() else "fp32"

    def kernels(wrapped: bool) -> list[str]:
        text = _run(CONV, wrapped, dtype, ONEDNN_VERBOSE="1", TMPDIR=str(tmp_path))
        return [line for line in text.splitlines() if line.startswith("onednn_verbose") and ",exec," in line]

    wrapped = kernels(True)
    assert wrapped and not any("amx" in line.lower() for line in wrapped)
    flags = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    if "amx_bf16" in flags.split():  # on a CPU with AMX the same convolution takes an AMX kernel without the wrapper
        assert any("amx" in line.lower() for line in kernels(False))


def test_without_a_command_it_says_how_to_use_it():
    res = subprocess.run([str(WRAPPER)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "usage" in res.stderr
