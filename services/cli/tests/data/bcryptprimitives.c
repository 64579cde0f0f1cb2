/* A stand-in for Windows' bcryptprimitives.dll, for a Wine that lacks it (Wine 8.0, Debian
 * 12): Rust's standard library imports its ProcessPrng (Windows 10 and later have it) for the
 * random keys of HashMap. tests/fmu_libraries.rs puts it beside the C master only when the
 * DLL failed to load without it. RtlGenRandom (advapi32's SystemFunction036) gives the bytes. */

#include <windows.h>

BOOLEAN WINAPI SystemFunction036(PVOID buffer, ULONG length);

__declspec(dllexport) BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T length) {
    while (length > 0) {
        ULONG n = length > 0x10000000 ? 0x10000000 : (ULONG)length;
        if (!SystemFunction036(data, n)) return FALSE;
        data += n;
        length -= n;
    }
    return TRUE;
}
