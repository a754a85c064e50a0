"""The precision training runs in on the CPU: float32 by default, bfloat16 autocast opt-in (forced, or where native).

``schedule.cpu_bf16`` is ``false`` (the default), ``true`` or ``auto``.
The default trains in float32 on every CPU, so one config trains the same
model wherever it runs (no default depends on the CPU's features).
``auto``, opt-in, turns bfloat16 autocast on when :func:`cpu_bf16_native`
says the CPU has bfloat16 arithmetic in hardware, and trains in float32
elsewhere: on a CPU without it oneDNN still accepts bfloat16 but converts
to float32 around every kernel, and a step is slower than in float32
(4x on AVX512 CPUs, 18x on an AVX2-only one of this project's machines).

The rule of :func:`cpu_bf16_native` (what torch reports, no timing):

- x86-64: the CPU has AVX512-BF16 (``vdpbf16ps``: Cooper Lake, Sapphire
  Rapids and later, AMD Zen 4 and later) or AMX-BF16 (Sapphire Rapids and
  later), from ``torch.cpu.get_capabilities()`` (torch's cpuinfo; the
  ``torch.cpu._is_avx512_bf16_supported`` / ``_is_amx_tile_supported``
  probes where that is missing);
- aarch64: ``/proc/cpuinfo`` lists the ``bf16`` feature (Armv8.6 BF16:
  Neoverse V1/V2, Graviton 3 and later);
- and in both cases oneDNN can run bfloat16 at all
  (``torch.ops.mkldnn._is_mkldnn_bf16_supported()``). That probe alone is
  not the rule: it is also true on AVX512 CPUs without BF16, where bfloat16
  is emulated.

No timed matmul decides: the choice must come out the same in every process
of a run (a resumed run, every DDP rank, a test that kills and resumes a run),
and a timing threshold can flip under load. ``centerloc3d info`` reports a
timed bfloat16 / float32 matmul next to the rule, as evidence only.
The result is cached for the process.
"""
from __future__ import annotations

import functools
import platform
from pathlib import Path

import torch

SETTINGS = ("auto", True, False)


def cpu_capability() -> str:
    """The vector instruction set torch's own CPU kernels dispatch to (``DEFAULT``, ``AVX2``, ``AVX512``, ...)."""
    try:
        return str(torch.backends.cpu.get_cpu_capability())
    except Exception:  # pragma: no cover - very old or unusual builds
        return "unknown"


def cpuinfo_value(*keys: str) -> str | None:
    """The first non-empty value of ``/proc/cpuinfo`` under one of ``keys`` (lower case, e.g. ``"flags"``,
    ``"model name"``); None where the file or the key is absent."""
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip().lower() in keys and value.strip():
            return value.strip()
    return None


def _cpuinfo_flags() -> set[str]:
    """The CPU feature flags of ``/proc/cpuinfo`` (``flags`` on x86, ``Features`` on ARM); empty where it is absent."""
    return set((cpuinfo_value("flags", "features") or "").split())


def onednn_bf16() -> bool:
    """Whether oneDNN runs bfloat16 on this CPU at all, natively or emulated (AVX512 CPUs: yes; AVX2-only CPUs: no,
    torch's own kernels do). Not the rule of :func:`cpu_bf16_native` on its own (see the module)."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except Exception:
        return False


@functools.lru_cache(maxsize=1)
def bf16_features() -> tuple[str, ...]:
    """The hardware bfloat16 features found (empty: none, bfloat16 would be emulated). Cached."""
    if not onednn_bf16():
        return ()
    machine = platform.machine().lower()
    if machine in ("x86_64", "amd64", "i686", "x86"):
        get = getattr(torch.cpu, "get_capabilities", None)
        caps = get() if get is not None else {}
        if not caps:
            caps = {"avx512_bf16": getattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)(),
                    "amx_bf16": getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)()}
        return tuple(name for key, name in (("avx512_bf16", "AVX512-BF16"), ("amx_bf16", "AMX-BF16")) if caps.get(key))
    if machine in ("aarch64", "arm64"):
        return ("ARM BF16",) if "bf16" in _cpuinfo_flags() else ()
    return ()


def cpu_bf16_native() -> bool:
    """Whether this CPU runs bfloat16 arithmetic natively (see the module's rule). Cached."""
    return bool(bf16_features())


def _check_setting(setting) -> None:
    if not (isinstance(setting, bool) or setting == "auto"):
        raise ValueError(f"schedule.cpu_bf16 must be auto, true or false, got {setting!r}")


def resolve_cpu_bf16(setting, device_type: str = "cpu") -> tuple[bool, str]:
    """``(bfloat16 autocast on, reason)`` for ``schedule.cpu_bf16`` = ``setting`` on a ``device_type`` device.

    ``true`` / ``false`` force it; ``auto`` follows :func:`cpu_bf16_native`.
    Off on any device but the CPU (CUDA follows ``schedule.amp``).
    """
    _check_setting(setting)
    if device_type != "cpu":
        return False, f"schedule.cpu_bf16 applies to the CPU only (training on {device_type})"
    features = bf16_features()
    have = f"this CPU has {' and '.join(features)}" if features else "this CPU has no native bfloat16 (no AVX512-BF16, AMX-BF16 or ARM BF16)"
    if setting is True:
        return True, f"schedule.cpu_bf16: true (forced; {have}{'' if features else ': emulated, slower than float32'})"
    if setting is False:
        return False, f"schedule.cpu_bf16: false (float32 on every CPU; {have})"
    if features:
        return True, f"schedule.cpu_bf16: auto and {have}"
    return False, f"schedule.cpu_bf16: auto and {have}"


def training_precision(schedule, device_type: str) -> dict:
    """What a run of ``schedule`` (a ``ScheduleSection``) trains in on a ``device_type`` device, as the log records it.

    ``{"precision": "float32" | "bfloat16" | "float16", "cpu_bf16": setting, "amp": schedule.amp,
    "reason": ..., "cpu_capability": ..., "device": device_type}``.
    """
    if device_type == "cuda":
        on = bool(schedule.amp)
        precision, reason = ("float16" if on else "float32"), f"CUDA: schedule.amp: {'true' if on else 'false'}"
    else:
        on, reason = resolve_cpu_bf16(schedule.cpu_bf16, device_type)
        precision = "bfloat16" if on else "float32"
    return {"precision": precision, "cpu_bf16": schedule.cpu_bf16, "amp": bool(schedule.amp), "reason": reason,
            "cpu_capability": cpu_capability(), "device": device_type}


def describe(record: dict) -> str:
    """One line of a :func:`training_precision` record, as training prints it when it starts."""
    where = f"{record['device']}, torch CPU capability {record['cpu_capability']}" if record["device"] == "cpu" else record["device"]
    return f"precision: {record['precision']} ({record['reason']}; {where})"
