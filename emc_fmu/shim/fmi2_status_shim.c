/* fmi2_status_shim.c: the FMI 2.0 co-simulation binary of the EMC FMUs.
 *
 * pythonfmu 0.7.0's binary lets Python return only fmi2OK or fmi2Discard; an exception becomes
 * fmi2Fatal, after which that binary keeps using Python objects it has released (later calls
 * on the instance, even fmi2FreeInstance, can crash the host). This library sits in front of it
 * and gives the host the statuses the FMI standard asks for:
 *
 *  - a call during which the FMU logged an error-level message returns fmi2Error (the FMU
 *    refuses a bad master call, NaN input or out-of-range parameter that way: the message names
 *    the values);
 *  - value references and pointers are checked here, before any Python code runs: an unknown
 *    value reference, one of the wrong type, or a NULL array is fmi2Error, never a crash;
 *  - after fmi2Fatal the instance is sealed: every later call returns fmi2Fatal without
 *    touching pythonfmu, and fmi2FreeInstance releases only this library's part;
 *  - in a host without Python (a C/C++ tool) it loads libpython 3 first ($EMC_FMU_LIBPYTHON,
 *    else the newest the dynamic linker finds): pythonfmu's binary needs the Python C API;
 *    and it starts the interpreter itself, for good (see "One interpreter for every FMU").
 *
 * Messages. pythonfmu drops every message when logging is off, so its instance always logs to
 * this library, which forwards to the host: messages of status fmi2Error or worse always (the
 * reason of an error is never lost), the others when the host turned logging on and, if it
 * named categories in fmi2SetDebugLogging, only those categories.
 *
 * Built by `emc-fmu build` for each FMU with
 *   EMC_INNER_LIBRARY   file name of pythonfmu's binary, in the folder of this library
 *   EMC_VARIABLE_TYPES  one letter per value reference 0, 1, ...: R(eal) I(nteger) B(oolean)
 *                       S(tring), '-' for none
 *   EMC_MODEL_NAME      model identifier, for messages
 *   EMC_GUID            the guid of its modelDescription.xml (fmi2Instantiate checks it)
 * Standard C, POSIX dlopen, pthread and flockfile, and RTLD_DEFAULT (glibc, musl) only.
 */

#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#if !defined(EMC_INNER_LIBRARY) || !defined(EMC_VARIABLE_TYPES) || !defined(EMC_MODEL_NAME) \
    || !defined(EMC_GUID)
#error "define EMC_INNER_LIBRARY, EMC_VARIABLE_TYPES, EMC_MODEL_NAME and EMC_GUID"
#endif

static const char VARIABLE_TYPES[] = EMC_VARIABLE_TYPES;
#define N_VR (sizeof(VARIABLE_TYPES) - 1)

/* ------------------------------------------------------------------ pythonfmu's binary */

static struct {
    void *handle;
    fmi2SetDebugLoggingTYPE *setDebugLogging;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *getReal;
    fmi2GetIntegerTYPE *getInteger;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2GetStringTYPE *getString;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    fmi2GetFMUstateTYPE *getFMUstate;
    fmi2SetFMUstateTYPE *setFMUstate;
    fmi2FreeFMUstateTYPE *freeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *serializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *serializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *deSerializeFMUstate;
    fmi2DoStepTYPE *doStep;
    fmi2CancelStepTYPE *cancelStep;
    fmi2GetStatusTYPE *getStatus;
    fmi2GetRealStatusTYPE *getRealStatus;
    fmi2GetIntegerStatusTYPE *getIntegerStatus;
    fmi2GetBooleanStatusTYPE *getBooleanStatus;
    fmi2GetStringStatusTYPE *getStringStatus;
    void (*finalizePythonInterpreter)(void);
} inner;

/* pythonfmu's binary is loaded with the first live instance and unloaded with the last, as a
 * host that loads the FMU binary directly would (fmpy dlcloses it after fmi2FreeInstance):
 * every extraction of the FMU is a new path, so keeping it would pile up copies of it. An
 * instance sealed after fmi2Fatal is never freed, so its copy is never unloaded. */
static pthread_mutex_t inner_lock = PTHREAD_MUTEX_INITIALIZER;
static size_t n_live;               /* instances that hold the inner library (under the lock) */
static size_t n_instantiating;      /* pythonfmu fmi2Instantiate calls running (under the lock) */

/* One interpreter for every FMU.
 *
 * What pythonfmu 0.7.0's binary does (pythonfmu-export/src/pythonfmu/PySlaveInstance.cpp and
 * PyState.hpp): its first fmi2Instantiate creates a static std::shared_ptr<PyState>; the
 * PyState starts a worker thread that calls Py_Initialize() only if !Py_IsInitialized(), and
 * only then, when the PyState is destroyed (finalizePythonInterpreter(), which it also runs
 * from an __attribute__((destructor)) at unload), calls Py_Finalize() on that thread. If
 * Python was already running, its worker ends at once and it never finalises anything. Every
 * call, fmi2FreeInstance included, runs under PyGILState_Ensure.
 *
 * Each FMU has its own copy of that binary and of this library, loaded RTLD_LOCAL: they share
 * no static. With two pythonfmu FMUs in a C host, the first instantiated started Python and
 * owned it; freeing its last instance finalised Python under the other FMU's live instances,
 * whose next call (PyGILState_Ensure -> PyThreadState_New(interp = NULL)) crashed the host.
 *
 * So in a host that has no running interpreter this library starts it before pythonfmu's
 * binary looks (Py_InitializeEx(0), then PyEval_SaveThread so that pythonfmu's
 * PyGILState_Ensure can take the GIL from any thread) and never finalises it. Every pythonfmu
 * binary, of any FMU, then finds Python running and never finalises it either: nothing can
 * pull the interpreter from under a live instance, whatever the order of the frees, and the
 * process-wide place the FMUs agree on is the interpreter's own state, Py_IsInitialized(). The
 * interpreter lives until the process exits, as in any Python host; Python is not torn down at
 * exit (no Python code runs then). The alternatives were rejected: counting the instances of
 * all FMUs needs shared state that RTLD_LOCAL copies do not have, and the FMU that started
 * Python would have to keep its binary loaded (to finalise on its worker thread) after its
 * last instance, i.e. pile up copies; and finalising then restarting Python is fragile in
 * itself (extension modules that cannot be initialised twice).
 *
 * - In a Python host (fmpy) Python is running already: nothing is done, as before.
 * - Py_InitializeEx(0) installs no signal handlers: a C host keeps its own SIGINT and SIGPIPE
 *   (pythonfmu's Py_Initialize() would have replaced them).
 * - Two FMUs instantiated for the first time at once from two threads must not both start
 *   Python; their copies of this library share no mutex, but they share the C library's
 *   stderr, whose FILE lock (flockfile) is process-wide and recursive: the start is done under
 *   it, and Py_IsInitialized() is checked again inside.
 * - pythonfmu's PyState, which then owns nothing (its worker ended at once), is destroyed
 *   (finalizePythonInterpreter) as soon as no pythonfmu fmi2Instantiate of this FMU runs, see
 *   drop_python_state: the static shared_ptr is empty whenever the host may exit, even with
 *   live instances or an instance sealed after fmi2Fatal, so pythonfmu's exit path has nothing
 *   to destroy twice (see release_python_state). Nothing else holds a PyState: createInstance gives
 *   each instance a copy of its fmu_data made before it stores the PyState in its own copy.
 * - A plain pythonfmu FMU (without this library) instantiated before ours in a C host starts
 *   and owns Python itself and can still finalise it under our instances: out of our reach.
 */
static const char *ensure_python(char *why, size_t n) {
    int (*is_initialized)(void);
    void (*initialize_ex)(int);
    void *(*save_thread)(void);
    int running;

    /* where pythonfmu's own undefined Py* symbols were bound: the global scope */
    *(void **)&is_initialized = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_initialized && is_initialized()) return NULL;
    *(void **)&initialize_ex = dlsym(RTLD_DEFAULT, "Py_InitializeEx");
    *(void **)&save_thread = dlsym(RTLD_DEFAULT, "PyEval_SaveThread");
    if (!is_initialized || !initialize_ex || !save_thread) {
        snprintf(why, n, "pythonfmu's binary %s is loaded but Py_IsInitialized, Py_InitializeEx"
                 " or PyEval_SaveThread cannot be found in the process (a libpython 3 loaded"
                 " RTLD_LOCAL?): preload libpython3.X.so.1.0 or set EMC_FMU_LIBPYTHON",
                 EMC_INNER_LIBRARY);
        return why;
    }
    flockfile(stderr);
    running = is_initialized();
    if (!running) {
        initialize_ex(0);               /* aborts the host if Python cannot start, as
                                           pythonfmu's own Py_Initialize() would */
        running = is_initialized();
        if (running) save_thread();     /* release the GIL; the thread state is never needed
                                           again: Python is never finalised */
    }
    funlockfile(stderr);
    if (!running) {
        snprintf(why, n, "%s: Py_InitializeEx did not start Python", EMC_MODEL_NAME);
        return why;
    }
    return NULL;
}

/* Make the Python C API available to pythonfmu's binary in a host that has no Python: the
 * library named by $EMC_FMU_LIBPYTHON, else the first libpython 3 found by the dynamic linker.
 * NULL on success, else what was tried. */
static const char *load_python(void) {
    static const char *const candidates[] = {
        "libpython3.so", "libpython3.15.so.1.0", "libpython3.14.so.1.0", "libpython3.13.so.1.0",
        "libpython3.12.so.1.0", "libpython3.11.so.1.0", "libpython3.10.so.1.0"};
    const char *env = getenv("EMC_FMU_LIBPYTHON");
    size_t i;
    if (env && *env) return dlopen(env, RTLD_NOW | RTLD_GLOBAL) ? NULL : env;
    for (i = 0; i < sizeof candidates / sizeof candidates[0]; i++)
        if (dlopen(candidates[i], RTLD_NOW | RTLD_GLOBAL)) return NULL;
    return "libpython3.so and libpython3.10-3.15.so.1.0";
}

/* Load pythonfmu's binary from the folder of this library; NULL on success, else a reason. */
static const char *load_inner(char *why, size_t n) {
    Dl_info info;
    char path[4096];
    const char *slash;
    size_t dir;
    void *h;

    if (inner.handle) return NULL;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) {
        snprintf(why, n, "cannot locate the FMU binary itself (dladdr failed)");
        return why;
    }
    slash = strrchr(info.dli_fname, '/');
    dir = slash ? (size_t)(slash - info.dli_fname) + 1 : 0;
    if (dir + strlen(EMC_INNER_LIBRARY) + 1 > sizeof path) {
        snprintf(why, n, "the path of the FMU binary is too long: %s", info.dli_fname);
        return why;
    }
    memcpy(path, info.dli_fname, dir);
    strcpy(path + dir, EMC_INNER_LIBRARY);
    h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        char err[1024];
        const char *e = dlerror();
        snprintf(err, sizeof err, "%s", e ? e : "unknown dlopen error");  /* dlerror's text
                                                                          dies at the next call */
        if (strstr(err, "undefined symbol") && strstr(err, "Py")) {
            /* a host without Python (a C/C++ tool): bring in libpython, then try again */
            const char *tried = load_python();
            if (tried) {
                snprintf(why, n, "cannot load pythonfmu's binary %s: %s; it needs the Python 3"
                         " shared library, and loading %s failed (set EMC_FMU_LIBPYTHON to the"
                         " path of libpython3.X.so.1.0, or preload it)", path, err, tried);
                return why;
            }
            h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
            if (!h) {
                e = dlerror();
                snprintf(err, sizeof err, "%s", e ? e : "unknown dlopen error");
            }
        }
        if (!h) {
            snprintf(why, n, "cannot load pythonfmu's binary %s: %s", path, err);
            return why;
        }
    }
#define LOAD(field, symbol) inner.field = (symbol##TYPE *)dlsym(h, #symbol)
    LOAD(setDebugLogging, fmi2SetDebugLogging);
    LOAD(instantiate, fmi2Instantiate);
    LOAD(freeInstance, fmi2FreeInstance);
    LOAD(setupExperiment, fmi2SetupExperiment);
    LOAD(enterInitializationMode, fmi2EnterInitializationMode);
    LOAD(exitInitializationMode, fmi2ExitInitializationMode);
    LOAD(terminate, fmi2Terminate);
    LOAD(reset, fmi2Reset);
    LOAD(getReal, fmi2GetReal);
    LOAD(getInteger, fmi2GetInteger);
    LOAD(getBoolean, fmi2GetBoolean);
    LOAD(getString, fmi2GetString);
    LOAD(setReal, fmi2SetReal);
    LOAD(setInteger, fmi2SetInteger);
    LOAD(setBoolean, fmi2SetBoolean);
    LOAD(setString, fmi2SetString);
    LOAD(getFMUstate, fmi2GetFMUstate);
    LOAD(setFMUstate, fmi2SetFMUstate);
    LOAD(freeFMUstate, fmi2FreeFMUstate);
    LOAD(serializedFMUstateSize, fmi2SerializedFMUstateSize);
    LOAD(serializeFMUstate, fmi2SerializeFMUstate);
    LOAD(deSerializeFMUstate, fmi2DeSerializeFMUstate);
    LOAD(doStep, fmi2DoStep);
    LOAD(cancelStep, fmi2CancelStep);
    LOAD(getStatus, fmi2GetStatus);
    LOAD(getRealStatus, fmi2GetRealStatus);
    LOAD(getIntegerStatus, fmi2GetIntegerStatus);
    LOAD(getBooleanStatus, fmi2GetBooleanStatus);
    LOAD(getStringStatus, fmi2GetStringStatus);
#undef LOAD
    *(void **)&inner.finalizePythonInterpreter = dlsym(h, "finalizePythonInterpreter");
    if (!inner.instantiate || !inner.freeInstance || !inner.doStep || !inner.getReal) {
        snprintf(why, n, "%s does not export the FMI 2.0 co-simulation functions", path);
        dlclose(h);
        memset(&inner, 0, sizeof inner);
        return why;
    }
    inner.handle = h;
    return NULL;
}

/* pythonfmu releases its Python state (the static std::shared_ptr<PyState>) in
 * finalizePythonInterpreter, which it also runs at unload (__attribute__((destructor))); the
 * first copy of its binary is never really unloaded (its STB_GNU_UNIQUE symbols make it
 * NODELETE), and at exit the C++ destructor of that shared_ptr runs first, from the exit
 * handlers, then _dl_fini runs finalizePythonInterpreter on the destroyed shared_ptr: a
 * use-after-free that aborted hosts at exit. Keeping the shared_ptr empty leaves nothing for
 * exit to destroy twice. It never finalises Python: this library started Python before
 * pythonfmu looked (ensure_python), or the host runs it, so no PyState owns it. Under the lock. */
static void release_python_state(void) {
    if (inner.finalizePythonInterpreter) inner.finalizePythonInterpreter();
}

/* A pythonfmu fmi2Instantiate of this FMU has returned: drop the PyState it made unless
 * another one is running (createInstance reads and writes the shared_ptr under pythonfmu's own
 * mutex, finalizePythonInterpreter without it: never both at once). */
static void drop_python_state(void) {
    pthread_mutex_lock(&inner_lock);
    if (n_instantiating > 0 && --n_instantiating == 0) release_python_state();
    pthread_mutex_unlock(&inner_lock);
}

/* One instance no longer needs the inner library: unload it with the last one. */
static void release_inner(void) {
    pthread_mutex_lock(&inner_lock);
    if (n_live > 0 && --n_live == 0 && inner.handle) {
        release_python_state();         /* empty already (drop_python_state); unloading
                                           must not depend on that */
        dlclose(inner.handle);
        memset(&inner, 0, sizeof inner);
    }
    pthread_mutex_unlock(&inner_lock);
}

/* ------------------------------------------------------------------ one instance */

typedef struct {
    fmi2Component inner;            /* pythonfmu's instance */
    fmi2CallbackFunctions host;     /* the host's callbacks */
    fmi2CallbackFunctions mine;     /* handed to pythonfmu: our logger, the host's memory */
    char *name;
    fmi2Status worst;               /* worst status logged during the current call */
    int depth;                      /* > 0 while pythonfmu runs a call (re-entry from a logger) */
    int fatal;                      /* pythonfmu returned fmi2Fatal: never call it again */
    int logging;                    /* the host wants messages below fmi2Error */
    size_t n_categories;            /* ... of these categories only (0: all) */
    char **categories;
} Instance;

static void free_categories(Instance *s) {
    size_t i;
    for (i = 0; i < s->n_categories; i++) free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}

static int wanted(const Instance *s, fmi2Status status, fmi2String category) {
    size_t i;
    if (status >= fmi2Error) return 1;
    if (!s->logging) return 0;
    if (s->n_categories == 0) return 1;
    for (i = 0; i < s->n_categories; i++)
        if (category && strcmp(category, s->categories[i]) == 0) return 1;
    return 0;
}

/* Hand a finished text to the host's printf-style logger unchanged: '%' doubled, no args. */
static void emit(const fmi2CallbackFunctions *host, const char *name, fmi2Status status,
                 fmi2String category, const char *text) {
    size_t n = 0, i, j;
    char *escaped;
    if (!host->logger) return;
    for (i = 0; text[i]; i++) n += text[i] == '%' ? 2 : 1;
    escaped = (char *)malloc(n + 1);
    if (!escaped) {
        host->logger(host->componentEnvironment, name, status, category,
                     "(message lost: out of memory)");
        return;
    }
    for (i = 0, j = 0; text[i]; i++) {
        escaped[j++] = text[i];
        if (text[i] == '%') escaped[j++] = '%';
    }
    escaped[j] = '\0';
    host->logger(host->componentEnvironment, name, status, category, escaped);
    free(escaped);
}

/* Record a message and pass it on if the host wants it. */
static void deliver(Instance *s, fmi2Status status, fmi2String category, const char *text) {
    if (status > s->worst) s->worst = status;
    if (wanted(s, status, category)) emit(&s->host, s->name, status, category, text);
}

/* The logger pythonfmu calls (componentEnvironment is the Instance). pythonfmu 0.7.0 passes the
 * text of a message as the printf format, without arguments, so it is never formatted here: a
 * Python exception text may hold "%s". Text whose every '%' is doubled (what emc_fmu's own
 * messages do for printf) has the pairs undone; any other text is passed on as it is. */
static void inner_logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                         fmi2String category, fmi2String message, ...) {
    Instance *s = (Instance *)env;
    const char *m = message ? message : "";
    size_t i, j, n = strlen(m);
    int doubled = 1;
    char *text;
    (void)instanceName;
    if (!s) return;
    for (i = 0; i < n && doubled; i++)
        if (m[i] == '%') doubled = m[++i] == '%';
    if (!doubled || !strchr(m, '%') || !(text = (char *)malloc(n + 1))) {
        deliver(s, status, category, m);
        return;
    }
    for (i = 0, j = 0; i < n; i++) {
        text[j++] = m[i];
        if (m[i] == '%') i++;   /* skip the second of the pair */
    }
    text[j] = '\0';
    deliver(s, status, category, text);
    free(text);
}

/* A message of this library, with the instance name in front as the FMU's own messages have. */
static fmi2Status refuse(Instance *s, fmi2Status status, const char *fmt, ...) {
    char text[1024];
    va_list ap;
    const char *category = status >= fmi2Fatal ? "logStatusFatal"
                           : status >= fmi2Error ? "logStatusError" : "logStatusWarning";
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    deliver(s, status, category, text);
    return status;
}

/* Begin a forwarded call: the instance is valid and not sealed by an earlier fmi2Fatal. */
#define ENTER(c, call)                                                                       \
    Instance *s = (Instance *)(c);                                                           \
    if (!s) return fmi2Error;                                                                \
    if (s->fatal)                                                                            \
        return refuse(s, fmi2Fatal, "%s: %s refused: the instance returned fmi2Fatal earlier " \
                      "and cannot be used any more (free it)", s->name, call);               \
    if (s->depth == 0) s->worst = fmi2OK

/* The status of a forwarded call: fmi2Error if an error was logged during it, sealed on Fatal.
 * A call made from the host's logger while pythonfmu runs another (depth > 0) adds its messages
 * to the outer call's and returns pythonfmu's own status. */
static fmi2Status leave(Instance *s, fmi2Status status) {
    s->depth--;
    if (status == fmi2Fatal || (s->depth == 0 && s->worst >= fmi2Fatal)) {
        s->fatal = 1;
        return fmi2Fatal;
    }
    if (s->depth == 0 && s->worst >= fmi2Error && status < fmi2Error) return fmi2Error;
    return status;
}

/* Call pythonfmu: FORWARD(inner.doStep(s->inner, ...)). */
#define FORWARD(expr) (s->depth++, leave(s, (expr)))

#define MISSING(field, call)                                                                 \
    if (!inner.field) return refuse(s, fmi2Error, "%s: %s is not supported by this FMU",     \
                                    s->name, call)

static const char *type_name(char t) {
    switch (t) {
    case 'R': return "a Real";
    case 'I': return "an Integer";
    case 'B': return "a Boolean";
    case 'S': return "a String";
    default: return "not a known";
    }
}

/* Check a value-reference array of type t; fmi2OK or the (logged) fmi2Error. */
static fmi2Status check_vrs(Instance *s, const char *call, char t, const fmi2ValueReference vr[],
                            size_t nvr, const void *value) {
    size_t i;
    if (nvr == 0) return fmi2OK;
    if (!vr || !value)
        return refuse(s, fmi2Error, "%s: %s with nvr = %lu but vr = %p, value = %p: expected "
                      "two arrays of nvr elements", s->name, call, (unsigned long)nvr,
                      (const void *)vr, value);
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= N_VR || VARIABLE_TYPES[vr[i]] != t) {
            char actual = vr[i] < N_VR ? VARIABLE_TYPES[vr[i]] : '-';
            return refuse(s, fmi2Error, "%s: %s: vr[%lu] = %u is %s variable of %s: expected "
                          "the value reference of %s variable", s->name, call,
                          (unsigned long)i, vr[i], type_name(actual), EMC_MODEL_NAME,
                          type_name(t));
        }
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMI 2.0 functions */

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

/* A refusal of fmi2Instantiate, before there is an instance. */
static fmi2Component refuse_instantiate(const fmi2CallbackFunctions *functions, const char *name,
                                        fmi2Status status, const char *fmt, ...) {
    char text[4400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    emit(functions, name, status, status >= fmi2Fatal ? "logStatusFatal" : "logStatusError", text);
    return NULL;
}

static int hex_value(char ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* The folder named by a resource location: a file URI (file:///p, file://localhost/p, file:/p,
 * %XX decoded) or an absolute path (not decoded). Writes it to out (size n); 0 if neither. */
static int resource_folder(const char *uri, char *out, size_t n) {
    const char *p = uri;
    size_t j = 0;
    int is_uri = 1;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    else is_uri = 0;            /* a plain path: taken as it is */
    if (p[0] != '/') return 0;
    for (; *p; p++) {
        char ch = *p;
        if (ch == '%' && is_uri) {
            int hi = hex_value(p[1]), lo = hi < 0 ? -1 : hex_value(p[2]);
            if (hi < 0 || lo < 0) return 0;
            ch = (char)(hi * 16 + lo);
            p += 2;
        }
        if (ch == '\0' || j + 1 >= n) return 0;
        out[j++] = ch;
    }
    while (j > 1 && out[j - 1] == '/') j--;
    out[j] = '\0';
    return 1;
}

/* pythonfmu hands over what the slave's __init__ logged only at its next call into Python: make
 * one (an empty getReal), so that an error there fails fmi2Instantiate or fmi2Reset rather than
 * the host's next, innocent call. */
static fmi2Status hand_over_init_messages(Instance *s) {
    return inner.getReal(s->inner, NULL, 0, NULL);
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {
    char why[4200], folder[4096], uri[3 * 4096 + 8], probe[4200];
    const char *name = instanceName ? instanceName : "";
    size_t i, j;
    FILE *f;
    Instance *s;

    if (!functions) return NULL;  /* nothing to report with */
    if (!instanceName || !*instanceName)
        return refuse_instantiate(functions, name, fmi2Error, "fmi2Instantiate: instanceName = %s:"
                                  " expected a non-empty string", instanceName ? "\"\"" : "NULL");
    if (fmuType != fmi2CoSimulation)
        return refuse_instantiate(functions, name, fmi2Error, "%s: fmi2Instantiate: fmuType = %d:"
                                  " expected fmi2CoSimulation (%d): %s is a co-simulation FMU",
                                  name, (int)fmuType, (int)fmi2CoSimulation, EMC_MODEL_NAME);
    if (!fmuGUID || strcmp(fmuGUID, EMC_GUID) != 0)
        return refuse_instantiate(functions, name, fmi2Error, "%s: fmi2Instantiate: fmuGUID = %s:"
                                  " expected %s (the guid of this FMU's modelDescription.xml)",
                                  name, fmuGUID ? fmuGUID : "NULL", EMC_GUID);
    if (!fmuResourceLocation || !resource_folder(fmuResourceLocation, folder, sizeof folder))
        return refuse_instantiate(functions, name, fmi2Error, "%s: fmi2Instantiate:"
                                  " fmuResourceLocation = %s: expected a file URI of the FMU's"
                                  " resources folder (file:///...)", name,
                                  fmuResourceLocation ? fmuResourceLocation : "NULL");
    snprintf(probe, sizeof probe, "%s/slavemodule.txt", folder);
    if (strstr(folder, "%20") || !(f = fopen(probe, "r")))
        return refuse_instantiate(functions, name, fmi2Error, "%s: fmi2Instantiate:"
                                  " fmuResourceLocation = %s: %s is not this FMU's resources folder"
                                  " (no readable slavemodule.txt)", name, fmuResourceLocation,
                                  folder);
    fclose(f);
    /* pythonfmu strips "file://" and decodes "%20" only */
    memcpy(uri, "file://", 7);
    for (i = 0, j = 7; folder[i]; i++) {
        if (folder[i] == ' ') { memcpy(uri + j, "%20", 3); j += 3; }
        else uri[j++] = folder[i];
    }
    uri[j] = '\0';

    pthread_mutex_lock(&inner_lock);
    if (load_inner(why, sizeof why)) {
        pthread_mutex_unlock(&inner_lock);
        return refuse_instantiate(functions, name, fmi2Fatal, "%s", why);
    }
    n_live++;
    if (ensure_python(why, sizeof why)) {       /* before pythonfmu's PyState looks */
        pthread_mutex_unlock(&inner_lock);
        release_inner();
        return refuse_instantiate(functions, name, fmi2Fatal, "%s", why);
    }
    pthread_mutex_unlock(&inner_lock);
    s = (Instance *)calloc(1, sizeof *s);
    if (!s || !(s->name = strdup(name))) {
        free(s);
        release_inner();
        return refuse_instantiate(functions, name, fmi2Fatal, "%s: out of memory", name);
    }
    s->host = *functions;
    s->mine = *functions;
    s->mine.logger = inner_logger;
    s->mine.stepFinished = NULL;        /* no asynchronous doStep */
    s->mine.componentEnvironment = s;
    s->logging = loggingOn != fmi2False;
    pthread_mutex_lock(&inner_lock);
    n_instantiating++;
    pthread_mutex_unlock(&inner_lock);
    /* always on inside: pythonfmu would drop the error messages otherwise */
    s->inner = inner.instantiate(instanceName, fmuType, fmuGUID, uri, &s->mine, visible, fmi2True);
    drop_python_state();
    if (s->inner) hand_over_init_messages(s);
    if (!s->inner || s->worst >= fmi2Error) {
        if (s->inner) inner.freeInstance(s->inner);
        free(s->name);
        free(s);
        release_inner();
        return NULL;
    }
    return s;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c) {
    Instance *s = (Instance *)c;
    if (!s) return;
    if (!s->fatal) {
        inner.freeInstance(s->inner);
        release_inner();
    }
    /* after fmi2Fatal pythonfmu's instance is abandoned (freeing it can crash the host), and
       its library stays loaded */
    free_categories(s);
    free(s->name);
    free(s);
}

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn,
                                           size_t nCategories, const fmi2String categories[]) {
    size_t i;
    ENTER(c, "fmi2SetDebugLogging");
    if (nCategories > 0 && !categories)
        return refuse(s, fmi2Error, "%s: fmi2SetDebugLogging with nCategories = %lu but "
                      "categories = NULL", s->name, (unsigned long)nCategories);
    free_categories(s);
    s->logging = loggingOn != fmi2False;
    if (s->logging && nCategories > 0) {
        s->categories = (char **)calloc(nCategories, sizeof(char *));
        if (!s->categories) return refuse(s, fmi2Error, "%s: out of memory", s->name);
        for (i = 0; i < nCategories; i++) {
            s->categories[i] = strdup(categories[i] ? categories[i] : "");
            if (!s->categories[i]) {
                free_categories(s);
                return refuse(s, fmi2Error, "%s: out of memory", s->name);
            }
            s->n_categories = i + 1;
        }
    }
    /* pythonfmu keeps logging everything to us; the filter above is ours */
    return inner.setDebugLogging ? FORWARD(inner.setDebugLogging(s->inner, fmi2True, 0, NULL))
                                 : fmi2OK;
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                                           fmi2Real tolerance, fmi2Real startTime,
                                           fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER(c, "fmi2SetupExperiment");
    MISSING(setupExperiment, "fmi2SetupExperiment");
    return FORWARD(inner.setupExperiment(s->inner, toleranceDefined, tolerance, startTime,
                                          stopTimeDefined, stopTime));
}

#define FORWARD0(fn, field)                                                                  \
    FMI2_Export fmi2Status fn(fmi2Component c) {                                             \
        ENTER(c, #fn);                                                                       \
        MISSING(field, #fn);                                                                 \
        return FORWARD(inner.field(s->inner));                                              \
    }

FORWARD0(fmi2EnterInitializationMode, enterInitializationMode)
FORWARD0(fmi2ExitInitializationMode, exitInitializationMode)
FORWARD0(fmi2Terminate, terminate)
FORWARD0(fmi2CancelStep, cancelStep)

FMI2_Export fmi2Status fmi2Reset(fmi2Component c) {
    fmi2Status status;
    ENTER(c, "fmi2Reset");
    MISSING(reset, "fmi2Reset");
    s->depth++;
    status = inner.reset(s->inner);                     /* runs the slave's __init__ again */
    if (status < fmi2Error) {
        fmi2Status handed = hand_over_init_messages(s);
        if (handed > status) status = handed;
    }
    return leave(s, status);
}

#define GETSET(fn, field, letter, ctype)                                                     \
    FMI2_Export fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,    \
                              ctype value[]) {                                               \
        fmi2Status checked;                                                                  \
        ENTER(c, #fn);                                                                       \
        MISSING(field, #fn);                                                                 \
        checked = check_vrs(s, #fn, letter, vr, nvr, value);                                 \
        if (checked != fmi2OK) return checked;                                               \
        if (nvr == 0) return fmi2OK;                                                         \
        return FORWARD(inner.field(s->inner, vr, nvr, value));                              \
    }

GETSET(fmi2GetReal, getReal, 'R', fmi2Real)
GETSET(fmi2GetInteger, getInteger, 'I', fmi2Integer)
GETSET(fmi2GetBoolean, getBoolean, 'B', fmi2Boolean)
GETSET(fmi2GetString, getString, 'S', fmi2String)
GETSET(fmi2SetReal, setReal, 'R', const fmi2Real)
GETSET(fmi2SetInteger, setInteger, 'I', const fmi2Integer)
GETSET(fmi2SetBoolean, setBoolean, 'B', const fmi2Boolean)

FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[]) {
    fmi2Status checked;
    size_t i;
    ENTER(c, "fmi2SetString");
    MISSING(setString, "fmi2SetString");
    checked = check_vrs(s, "fmi2SetString", 'S', vr, nvr, value);
    if (checked != fmi2OK) return checked;
    if (nvr == 0) return fmi2OK;
    for (i = 0; i < nvr; i++)
        if (!value[i])
            return refuse(s, fmi2Error, "%s: fmi2SetString: value[%lu] = NULL for vr %u: expected a"
                          " string", s->name, (unsigned long)i, vr[i]);
    return FORWARD(inner.setString(s->inner, vr, nvr, value));
}

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER(c, "fmi2GetFMUstate");
    MISSING(getFMUstate, "fmi2GetFMUstate");
    if (!FMUstate) return refuse(s, fmi2Error, "%s: fmi2GetFMUstate with FMUstate = NULL", s->name);
    if (*FMUstate) {
        /* a state copied earlier, to be updated: pythonfmu always makes a new one, so free it */
        fmi2Status freed;
        MISSING(freeFMUstate, "fmi2FreeFMUstate");
        freed = FORWARD(inner.freeFMUstate(s->inner, FMUstate));
        if (freed > fmi2Warning) return freed;
        *FMUstate = NULL;
    }
    return FORWARD(inner.getFMUstate(s->inner, FMUstate));
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ENTER(c, "fmi2SetFMUstate");
    MISSING(setFMUstate, "fmi2SetFMUstate");
    if (!FMUstate) return refuse(s, fmi2Error, "%s: fmi2SetFMUstate with FMUstate = NULL", s->name);
    return FORWARD(inner.setFMUstate(s->inner, FMUstate));
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    fmi2Status status;
    ENTER(c, "fmi2FreeFMUstate");
    MISSING(freeFMUstate, "fmi2FreeFMUstate");
    if (!FMUstate || !*FMUstate) return fmi2OK;  /* nothing to free */
    status = FORWARD(inner.freeFMUstate(s->inner, FMUstate));
    if (status <= fmi2Warning) *FMUstate = NULL;  /* as the standard asks; pythonfmu does not */
    return status;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate,
                                                  size_t *size) {
    ENTER(c, "fmi2SerializedFMUstateSize");
    MISSING(serializedFMUstateSize, "fmi2SerializedFMUstateSize");
    if (!FMUstate || !size)
        return refuse(s, fmi2Error, "%s: fmi2SerializedFMUstateSize with a NULL FMUstate or size",
                      s->name);
    return FORWARD(inner.serializedFMUstateSize(s->inner, FMUstate, size));
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                             fmi2Byte serializedState[], size_t size) {
    size_t needed = 0;
    fmi2Status status;
    ENTER(c, "fmi2SerializeFMUstate");
    MISSING(serializeFMUstate, "fmi2SerializeFMUstate");
    MISSING(serializedFMUstateSize, "fmi2SerializedFMUstateSize");
    if (!FMUstate || !serializedState)
        return refuse(s, fmi2Error, "%s: fmi2SerializeFMUstate with a NULL FMUstate or buffer",
                      s->name);
    /* pythonfmu copies `size` bytes whatever the state's size: give it exactly that size */
    status = FORWARD(inner.serializedFMUstateSize(s->inner, FMUstate, &needed));
    if (status > fmi2Warning) return status;
    if (size < needed)
        return refuse(s, fmi2Error, "%s: fmi2SerializeFMUstate: size = %lu: expected at least %lu"
                      " bytes (fmi2SerializedFMUstateSize)", s->name, (unsigned long)size,
                      (unsigned long)needed);
    return FORWARD(inner.serializeFMUstate(s->inner, FMUstate, serializedState, needed));
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                               size_t size, fmi2FMUstate *FMUstate) {
    ENTER(c, "fmi2DeSerializeFMUstate");
    MISSING(deSerializeFMUstate, "fmi2DeSerializeFMUstate");
    if (!FMUstate || (size > 0 && !serializedState))
        return refuse(s, fmi2Error, "%s: fmi2DeSerializeFMUstate with a NULL buffer or FMUstate",
                      s->name);
    return FORWARD(inner.deSerializeFMUstate(s->inner, serializedState, size, FMUstate));
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
                                                    const fmi2ValueReference vUnknown_ref[],
                                                    size_t nUnknown,
                                                    const fmi2ValueReference vKnown_ref[],
                                                    size_t nKnown, const fmi2Real dvKnown[],
                                                    fmi2Real dvUnknown[]) {
    ENTER(c, "fmi2GetDirectionalDerivative");
    /* canProvideDirectionalDerivative is false in modelDescription.xml */
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    return refuse(s, fmi2Error, "%s: fmi2GetDirectionalDerivative is not supported by this FMU "
                  "(canProvideDirectionalDerivative = false)", s->name);
}

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                   size_t nvr, const fmi2Integer order[],
                                                   const fmi2Real value[]) {
    ENTER(c, "fmi2SetRealInputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    return refuse(s, fmi2Error, "%s: fmi2SetRealInputDerivatives is not supported by this FMU "
                  "(canInterpolateInputs = false)", s->name);
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c,
                                                    const fmi2ValueReference vr[], size_t nvr,
                                                    const fmi2Integer order[], fmi2Real value[]) {
    ENTER(c, "fmi2GetRealOutputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    return refuse(s, fmi2Error, "%s: fmi2GetRealOutputDerivatives is not supported by this FMU "
                  "(maxOutputDerivativeOrder = 0)", s->name);
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ENTER(c, "fmi2DoStep");
    return FORWARD(inner.doStep(s->inner, currentCommunicationPoint, communicationStepSize,
                                 noSetFMUStatePriorToCurrentPoint));
}

#define STATUS(fn, field, ctype)                                                             \
    FMI2_Export fmi2Status fn(fmi2Component c, const fmi2StatusKind kind, ctype *value) {    \
        ENTER(c, #fn);                                                                       \
        MISSING(field, #fn);                                                                 \
        if (!value) return refuse(s, fmi2Error, "%s: " #fn " with value = NULL", s->name);   \
        return FORWARD(inner.field(s->inner, kind, value));                                 \
    }

STATUS(fmi2GetStatus, getStatus, fmi2Status)
STATUS(fmi2GetRealStatus, getRealStatus, fmi2Real)
STATUS(fmi2GetIntegerStatus, getIntegerStatus, fmi2Integer)
STATUS(fmi2GetBooleanStatus, getBooleanStatus, fmi2Boolean)
STATUS(fmi2GetStringStatus, getStringStatus, fmi2String)
