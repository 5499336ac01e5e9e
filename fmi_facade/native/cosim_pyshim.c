/*
 * cosim_pyshim: lets a pythonfmu 0.7 FMU load and run in hosts that are not Python
 * programs (the FMU Compliance Checker, fmusim, ecos, Simulink, Dymola).
 *
 * pythonfmu's binary leaves every Python symbol undefined (it expects to live inside a
 * Python process), so a C host fails with "undefined symbol: _Py_NoneStruct" or
 * crashes. This library is added as a DT_NEEDED dependency of the FMU's binary
 * (patchelf), so the loader runs its constructor before the binary's own code. It
 *
 *   1. links the libpython the FMU was built with, so that the binary's Py* symbols
 *      resolve when the host loads it, and makes it RTLD_GLOBAL: hosts open FMUs with
 *      RTLD_LOCAL, and the C extension modules the interpreter imports later (numpy's)
 *      look their Py* symbols up in the global scope, so a plain dependency is not
 *      enough;
 *   2. if no interpreter runs yet, starts one on the Python environment the FMU was built
 *      from (its executable, so that its pyvenv.cfg and site-packages are found), with
 *      no environment variables needed, and releases the GIL for pythonfmu, which takes
 *      it on every call;
 *   3. never finalises that interpreter. pythonfmu finalises only an interpreter it
 *      started itself; Py_Finalize with scipy loaded corrupted the heap at host exit
 *      ("free(): corrupted unsorted chunks"). The process exit reclaims everything.
 *
 * In a Python host (fmpy) an interpreter is already running and the library does
 * nothing. Paths are baked in at build time: COSIM_LIBPYTHON and COSIM_PYTHON.
 */
#define _GNU_SOURCE
#include <Python.h>
#include <dlfcn.h>
#include <stdio.h>

#if !defined(COSIM_LIBPYTHON) || !defined(COSIM_PYTHON)
#error "define COSIM_LIBPYTHON (path of libpython) and COSIM_PYTHON (the Python executable)"
#endif

__attribute__((constructor)) static void cosim_pyshim_start(void)
{
    /* The FMU's binary already resolved its Py* symbols against libpython, a dependency
     * of this library, in the host's local scope. Make them global for the extension
     * modules. In a Python host this finds the interpreter's own libpython, or (for a
     * statically linked interpreter) loads a copy that stays unused. */
    if (!dlopen(COSIM_LIBPYTHON, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD)
        && !dlopen(COSIM_LIBPYTHON, RTLD_NOW | RTLD_GLOBAL)) {
        fprintf(stderr, "cosim_pyshim: cannot load %s: %s\n", COSIM_LIBPYTHON, dlerror());
        return;
    }
    if (Py_IsInitialized())
        return; /* a Python host */

    PyConfig config;
    PyConfig_InitPythonConfig(&config);
    PyStatus status = PyConfig_SetBytesString(&config, &config.program_name, COSIM_PYTHON);
    if (!PyStatus_Exception(status))
        status = Py_InitializeFromConfig(&config);
    PyConfig_Clear(&config);
    if (PyStatus_Exception(status)) {
        fprintf(stderr, "cosim_pyshim: cannot start Python from %s: %s\n", COSIM_PYTHON,
                status.err_msg ? status.err_msg : "unknown error");
        return;
    }
    PyEval_SaveThread(); /* pythonfmu takes the GIL with PyGILState_Ensure on every call */
}
