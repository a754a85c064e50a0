/* An LD_PRELOAD shim for scripts/without_amx.sh: arch_prctl(ARCH_REQ_XCOMP_PERM) is refused (EPERM) and
   arch_prctl(ARCH_GET_XCOMP_PERM) reports the legacy x87 and SSE states only, so that a library asking
   Linux for the AMX tile state (oneDNN, onnxruntime's MLAS) is told no and takes its AVX-512 kernels.
   Every other system call goes to the C library's syscall(). */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <stdarg.h>
#include <sys/syscall.h>

#define ARCH_GET_XCOMP_PERM 0x1022
#define ARCH_REQ_XCOMP_PERM 0x1023
#define LEGACY_STATES 0x3UL /* x87 | SSE */

long syscall(long number, ...) {
    static long (*real)(long, ...);
    long a[6];
    va_list ap;
    va_start(ap, number);
    for (int i = 0; i < 6; i++) a[i] = va_arg(ap, long);
    va_end(ap);
#ifdef SYS_arch_prctl /* x86-64; elsewhere the shim passes everything on */
    if (number == SYS_arch_prctl && a[0] == ARCH_REQ_XCOMP_PERM) {
        errno = EPERM;
        return -1;
    }
    if (number == SYS_arch_prctl && a[0] == ARCH_GET_XCOMP_PERM && a[1] != 0) {
        *(unsigned long *)a[1] = LEGACY_STATES;
        return 0;
    }
#endif
    if (real == 0) real = (long (*)(long, ...))dlsym(RTLD_NEXT, "syscall");
    return real(number, a[0], a[1], a[2], a[3], a[4], a[5]);
}
