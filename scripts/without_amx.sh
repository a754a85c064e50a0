#!/usr/bin/env bash
# Run a command as on a CPU with AVX-512 but without AMX or AVX512-BF16 (the slower machines of this
# project), on a CPU that has them:
#   scripts/without_amx.sh make bench-infer
#   scripts/without_amx.sh make demo DEMO_ARGS="--cpu-bf16 false"
# - oneDNN (torch's convolutions and matrix products) is capped at AVX512_CORE_VNNI: no AMX, no native
#   bfloat16 (bfloat16 is then emulated, ~5x slower than float32 here);
# - Linux's permission for the AMX tile state is refused to every library that asks for it (onnxruntime's
#   MLAS, oneDNN): the LD_PRELOAD shim scripts/without_amx/no_amx.c, compiled here with cc on first use.
# What it does not change: the CPUID flags (torch.cpu and `schedule.cpu_bf16: auto` still see AMX and
# AVX512-BF16, so pass float32 explicitly), VNNI, the clock and the caches.
set -euo pipefail
if [ $# -eq 0 ]; then
  echo "usage: $0 COMMAND [ARGS...]" >&2
  exit 2
fi
here="$(cd "$(dirname "$0")" && pwd)"
src="$here/without_amx/no_amx.c"
lib="${TMPDIR:-/tmp}/centerloc3d-no-amx-$(id -u).so"
if [ ! -f "$lib" ] || [ "$src" -nt "$lib" ]; then
  tmp="$lib.$$"
  cc -O2 -shared -fPIC -o "$tmp" "$src" -ldl
  mv -f "$tmp" "$lib"
fi
export LD_PRELOAD="$lib${LD_PRELOAD:+:$LD_PRELOAD}"
export ONEDNN_MAX_CPU_ISA=AVX512_CORE_VNNI
exec "$@"
