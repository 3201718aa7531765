/*
 * kimafmi.c - FMI 2.0 co-simulation binary of KimaTire.fmu: embeds CPython and drives the
 * pythonfmu slave class shipped in the FMU's resources (docs/fmu.md, "The native binary").
 *
 * The Python side is the same as with pythonfmu's binary: resources/slavemodule.txt names the
 * slave module; its Fmi2Slave subclass is instantiated with the keyword arguments instance_name,
 * resources, logger, visible; the FMI calls map to its methods (setup_experiment, do_step,
 * get_real, set_real, ..., _get_fmu_state, _set_fmu_state, _fmu_state_to_bytes,
 * _fmu_state_from_bytes) and its log_queue (from _get_log_queue) is drained to the host's
 * logger after every call.  What differs from pythonfmu 0.7:
 *   - no ELF destructor and no static C++ objects: the interpreter is initialised once (only if
 *     the process has none) and never finalised; stdout/stderr are flushed at exit;
 *   - linked against libpython (DT_NEEDED, RUNPATH), so a C host needs no LD_PRELOAD;
 *   - interpreter discovery from resources/kimafmi_python.cfg when PYTHONHOME and PYTHONPATH are
 *     unset (the build Python's executable, base prefix and site folders);
 *   - one Python thread state per host thread, kept for the thread's life (not one per call);
 *   - every file: URI form of FMI 2.0 (file:/p, file:///p, file://localhost/p, %XX escapes);
 *   - a Python exception gives fmi2Error (fmi2Fatal only when the interpreter is unusable), and
 *     its message always reaches the host's logger (as do slave log lines of status >= warning).
 *
 * C99, POSIX; build: solver/fmu_native.py.
 */
#define _GNU_SOURCE
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <ctype.h>
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

/* ------------------------------------------------------------------ FMI 2.0 types (standard ABI) */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;
#define fmi2True 1
#define fmi2False 0
#define EXPORT __attribute__((visibility("default")))

#if PY_VERSION_HEX >= 0x030D0000
#define IS_FINALIZING() Py_IsFinalizing()
#else
#define IS_FINALIZING() _Py_IsFinalizing()
#endif
#define CFG_FILE "kimafmi_python.cfg"
#define MAX_CATEGORIES 16

typedef struct {
    char *name;
    char *resources;                 /* plain path, no trailing slash */
    fmi2CallbackFunctions cb;
    int logging_on;
    int n_categories;                /* 0: all categories */
    char *categories[MAX_CATEGORIES];
    PyObject *cls, *slave, *queue;
    PyObject *ser_state, *ser_bytes; /* last serialised state (size query, then copy) */
    char **strings;                  /* fmi2GetString results, valid until the next call */
    size_t n_strings;
    double last_time;
} Inst;

/* ------------------------------------------------------------------ interpreter life cycle */
static pthread_once_t init_once = PTHREAD_ONCE_INIT;
static int py_ready = 0;                 /* 1: usable, -1: failed */
static int py_owned = 0;                 /* 1: this library initialised the interpreter */
static char py_error[1024] = "";
static pthread_key_t pin_key;
static __thread int thread_pinned = 0;
static PyObject *helpers = NULL;         /* namespace of the helper functions below */
static PyObject *s_set_real, *s_get_real, *s_do_step, *s_set_integer, *s_get_integer;

static const char HELPERS[] =
    "import importlib, sys\n"
    "def find_class(resources, modname):\n"
    "    if resources not in sys.path:\n"
    "        sys.path.insert(0, resources)\n"
    "    mod = importlib.import_module(modname)\n"
    "    best, depth, own = None, 0, False\n"
    "    for obj in list(vars(mod).values()):\n"
    "        if not isinstance(obj, type):\n"
    "            continue\n"
    "        names = [b.__name__ for b in obj.__mro__]\n"
    "        if 'Fmi2Slave' not in names[1:]:\n"
    "            continue\n"
    "        d, mine = names.index('Fmi2Slave'), obj.__module__ == mod.__name__\n"
    "        if (mine, d) > (own, depth):\n"
    "            best, depth, own = obj, d, mine\n"
    "    if best is None:\n"
    "        raise ImportError(f'{modname}: no subclass of Fmi2Slave in {mod.__file__}')\n"
    "    return best\n"
    "def add_site_dirs(dirs):\n"
    "    import site\n"
    "    for d in dirs:\n"
    "        site.addsitedir(d)\n"
    "def flush():\n"
    "    for s in (sys.stdout, sys.stderr):\n"
    "        try:\n"
    "            s.flush()\n"
    "        except Exception:\n"
    "            pass\n";

static void unpin_thread(void *tstate)
{
    /* a host thread that called into the FMU ends: delete its thread state.  Not through
     * PyGILState_Release: glibc may already have cleared Python's own thread-local slot. */
    if (tstate == NULL || !Py_IsInitialized() || IS_FINALIZING())
        return;
    PyEval_RestoreThread((PyThreadState *)tstate);
    PyThreadState_Clear((PyThreadState *)tstate);
    PyThreadState_DeleteCurrent();             /* also releases the GIL */
}

static void flush_at_exit(void)
{
    if (py_ready != 1 || !Py_IsInitialized() || IS_FINALIZING())
        return;
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *fn = PyDict_GetItemString(helpers, "flush");
    PyObject *x = fn ? PyObject_CallNoArgs(fn) : NULL;
    Py_XDECREF(x);
    PyErr_Clear();
    PyGILState_Release(g);
}

static int is_file(const char *p)
{
    struct stat st;
    return p != NULL && stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

static int is_dir(const char *p)
{
    struct stat st;
    return p != NULL && stat(p, &st) == 0 && S_ISDIR(st.st_mode);
}

/* resources/kimafmi_python.cfg: lines "executable=...", "home=...", "site=..." (several) */
typedef struct {
    char executable[4096], home[4096];
    char site[8][4096];
    int n_site;
} PyCfg;

static void read_cfg(const char *resources, PyCfg *cfg)
{
    char path[4200], line[4200];
    memset(cfg, 0, sizeof *cfg);
    snprintf(path, sizeof path, "%s/%s", resources, CFG_FILE);
    FILE *f = fopen(path, "r");
    if (f == NULL)
        return;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        char *eq = strchr(line, '=');
        if (line[0] == '#' || eq == NULL)
            continue;
        *eq = 0;
        const char *v = eq + 1;
        if (strcmp(line, "executable") == 0)
            snprintf(cfg->executable, sizeof cfg->executable, "%s", v);
        else if (strcmp(line, "home") == 0)
            snprintf(cfg->home, sizeof cfg->home, "%s", v);
        else if (strcmp(line, "site") == 0 && cfg->n_site < 8)
            snprintf(cfg->site[cfg->n_site++], sizeof cfg->site[0], "%s", v);
    }
    fclose(f);
}

static const char *init_resources = NULL;  /* argument of the one initialisation */

static void init_python(void)
{
    static PyCfg cfg;
    PyGILState_STATE g = PyGILState_UNLOCKED;
    char want[32];
    int use_cfg = 0;
    pthread_key_create(&pin_key, unpin_thread);
    snprintf(want, sizeof want, "%d.%d.", PY_MAJOR_VERSION, PY_MINOR_VERSION);
    if (strncmp(Py_GetVersion(), want, strlen(want)) != 0) {
        snprintf(py_error, sizeof py_error, "the process runs Python %.20s, this binary was built for %s",
                 Py_GetVersion(), PY_VERSION);
        py_ready = -1;
        return;
    }
    /* A host that dlopens this library RTLD_LOCAL puts libpython in a local scope, where the
     * extension modules (which do not link libpython) cannot see its symbols: make it global. */
    Dl_info info;
    if (dladdr((void *)&Py_IsInitialized, &info) && info.dli_fname != NULL)
        dlopen(info.dli_fname, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD);
    if (!Py_IsInitialized()) {
        PyConfig config;
        PyStatus st;
        const char *env_home = getenv("PYTHONHOME"), *env_path = getenv("PYTHONPATH");
        use_cfg = (env_home == NULL || !*env_home) && (env_path == NULL || !*env_path);
        read_cfg(init_resources, &cfg);
        PyConfig_InitPythonConfig(&config);
        config.install_signal_handlers = 0;      /* the host owns SIGINT */
        config.parse_argv = 0;
        if (use_cfg && is_file(cfg.executable))  /* as if that python ran (its venv included) */
            st = PyConfig_SetBytesString(&config, &config.program_name, cfg.executable);
        else if (use_cfg && is_dir(cfg.home))    /* the base prefix; site folders added below */
            st = PyConfig_SetBytesString(&config, &config.home, cfg.home);
        else
            st = PyStatus_Ok();
        if (!PyStatus_Exception(st))
            st = Py_InitializeFromConfig(&config);
        PyConfig_Clear(&config);
        if (PyStatus_Exception(st)) {
            snprintf(py_error, sizeof py_error, "Python initialisation failed: %s%s%s",
                     st.func ? st.func : "", st.func ? ": " : "", st.err_msg ? st.err_msg : "?");
            py_ready = -1;
            return;
        }
        py_owned = 1;
        thread_pinned = 1;                        /* the main thread state stays with this thread */
    } else {
        g = PyGILState_Ensure();
    }
    helpers = PyDict_New();
    PyObject *r = NULL;
    if (helpers != NULL && PyDict_SetItemString(helpers, "__builtins__", PyEval_GetBuiltins()) == 0)
        r = PyRun_String(HELPERS, Py_file_input, helpers, helpers);
    if (r != NULL && py_owned && use_cfg && !is_file(cfg.executable) && is_dir(cfg.home) && cfg.n_site) {
        PyObject *dirs = PyList_New(0), *fn = PyDict_GetItemString(helpers, "add_site_dirs");
        for (int i = 0; dirs != NULL && i < cfg.n_site; i++) {
            PyObject *s = PyUnicode_DecodeFSDefault(cfg.site[i]);
            if (s != NULL)
                PyList_Append(dirs, s);
            Py_XDECREF(s);
        }
        PyObject *x = (fn && dirs) ? PyObject_CallOneArg(fn, dirs) : NULL;
        if (x == NULL)
            PyErr_Print();
        Py_XDECREF(x);
        Py_XDECREF(dirs);
    }
    s_set_real = PyUnicode_InternFromString("set_real");
    s_get_real = PyUnicode_InternFromString("get_real");
    s_do_step = PyUnicode_InternFromString("do_step");
    s_set_integer = PyUnicode_InternFromString("set_integer");
    s_get_integer = PyUnicode_InternFromString("get_integer");
    if (r == NULL || !s_set_real || !s_get_real || !s_do_step || !s_set_integer || !s_get_integer) {
        PyErr_Print();
        snprintf(py_error, sizeof py_error, "the wrapper's helper code failed (see stderr)");
        py_ready = -1;
    } else {
        py_ready = 1;
    }
    Py_XDECREF(r);
    if (py_owned) {
        atexit(flush_at_exit);
        PyEval_SaveThread();                      /* release the GIL, keep the main thread state */
    } else {
        PyGILState_Release(g);
    }
}

/* Take the GIL; a host thread without a Python thread state gets one that it keeps. */
static PyGILState_STATE gil(void)
{
    if (!thread_pinned) {
        if (PyGILState_GetThisThreadState() == NULL) {
            PyGILState_Ensure();            /* creates the thread state (counter 1) ... */
            pthread_setspecific(pin_key, PyGILState_GetThisThreadState());
            PyEval_SaveThread();            /* ... and keeps it, without the GIL */
        }
        thread_pinned = 1;
    }
    return PyGILState_Ensure();
}

/* ------------------------------------------------------------------ logging */
static int category_on(const Inst *in, const char *cat)
{
    if (in->n_categories == 0)
        return 1;
    for (int i = 0; i < in->n_categories; i++)
        if (cat != NULL && strcmp(in->categories[i], cat) == 0)
            return 1;
    return 0;
}

static void logmsg(const Inst *in, fmi2Status st, const char *cat, const char *fmt, ...)
{
    char buf[4096];
    va_list ap;
    if (in == NULL || in->cb.logger == NULL)
        return;
    /* warnings, discards, errors and fatals always reach the host; the rest if logging is on */
    if (st == fmi2OK || st == fmi2Pending) {
        if (!in->logging_on || !category_on(in, cat))
            return;
    }
    char esc[2 * sizeof buf];
    size_t j = 0;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    /* the message argument is a printf format for C hosts, plain text for others (fmpy's
     * ctypes loggers): the text itself, with '%' doubled */
    for (const char *q = buf; *q && j < sizeof esc - 2; q++) {
        if (*q == '%')
            esc[j++] = '%';
        esc[j++] = *q;
    }
    esc[j] = 0;
    in->cb.logger(in->cb.componentEnvironment, in->name, st, cat ? cat : "logAll", esc);
}

static const char *status_category(fmi2Status st)
{
    static const char *names[] = {"logStatusOk", "logStatusWarning", "logStatusDiscard",
                                  "logStatusError", "logStatusFatal", "logStatusPending"};
    return (st >= fmi2OK && st <= fmi2Pending) ? names[st] : "logAll";
}

/* pass the slave's queued log lines to the host and empty the queue (GIL held) */
static void drain(Inst *in)
{
    if (in->queue == NULL || !PyList_Check(in->queue) || PyList_GET_SIZE(in->queue) == 0)
        return;
    Py_ssize_t n = PyList_GET_SIZE(in->queue);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *m = PyList_GET_ITEM(in->queue, i);
        PyObject *s = PyObject_GetAttrString(m, "status");
        PyObject *c = PyObject_GetAttrString(m, "category");
        PyObject *t = PyObject_GetAttrString(m, "msg");
        long status = s ? PyLong_AsLong(s) : (long)fmi2OK;
        const char *cat = (c && c != Py_None) ? PyUnicode_AsUTF8(c) : NULL;
        const char *txt = t ? PyUnicode_AsUTF8(t) : NULL;
        if (status < fmi2OK || status > fmi2Pending)
            status = fmi2OK;
        if (txt != NULL)
            logmsg(in, (fmi2Status)status, cat, "%s", txt);
        PyErr_Clear();
        Py_XDECREF(s);
        Py_XDECREF(c);
        Py_XDECREF(t);
    }
    PyList_SetSlice(in->queue, 0, n, NULL);
}

/* the pending Python exception -> fmi2Error (fmi2Fatal for process-wide ones), logged */
static fmi2Status py_fail(Inst *in, const char *where)
{
    PyObject *type, *value, *tb;
    fmi2Status st = fmi2Error;
    PyErr_Fetch(&type, &value, &tb);
    PyErr_NormalizeException(&type, &value, &tb);
    drain(in);                                 /* the slave's own lines first */
    if (type != NULL && (PyErr_GivenExceptionMatches(type, PyExc_MemoryError) ||
                         PyErr_GivenExceptionMatches(type, PyExc_SystemExit) ||
                         PyErr_GivenExceptionMatches(type, PyExc_KeyboardInterrupt)))
        st = fmi2Fatal;
    const char *tname = type ? ((PyTypeObject *)type)->tp_name : "error";
    PyObject *text = value ? PyObject_Str(value) : NULL;
    const char *msg = text ? PyUnicode_AsUTF8(text) : NULL;
    logmsg(in, st, status_category(st), "%s: %s: %s", where, tname, msg ? msg : "(no message)");
    PyErr_Clear();
    Py_XDECREF(text);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
    return st;
}

/* ------------------------------------------------------------------ resource URI */
static int hexval(int c)
{
    return isdigit(c) ? c - '0' : (isxdigit(c) ? (tolower(c) - 'a' + 10) : -1);
}

/* file:/p, file:///p, file://localhost/p (any case of scheme/host), %XX escapes; a plain absolute
 * path is accepted too (literally, no escapes).  Returns a malloc'ed path without trailing slash, or NULL with *why set. */
static char *uri_to_path(const char *uri, const char **why)
{
    const char *p;
    int decode = 1;
    if (uri == NULL || *uri == 0) {
        *why = "no resource location given";
        return NULL;
    }
    if (strncasecmp(uri, "file:", 5) == 0) {
        p = uri + 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            const char *slash = strchr(p, '/');
            if (slash == NULL) {
                *why = "no path after the authority";
                return NULL;
            }
            size_t hl = (size_t)(slash - p);
            if (!(hl == 0 || (hl == 9 && strncasecmp(p, "localhost", 9) == 0))) {
                *why = "remote hosts are not supported (only file:///path or file://localhost/path)";
                return NULL;
            }
            p = slash;
        }
        if (*p != '/') {
            *why = "the path of a file: URI must be absolute";
            return NULL;
        }
    } else if (uri[0] == '/') {              /* not a URI: taken literally */
        p = uri;
        decode = 0;
    } else {
        *why = "only file: URIs (or absolute paths) are supported";
        return NULL;
    }
    char *out = malloc(strlen(p) + 1), *o = out;
    if (out == NULL) {
        *why = "out of memory";
        return NULL;
    }
    for (; *p && (!decode || (*p != '?' && *p != '#')); p++) {
        if (*p == '%' && decode) {
            int hi = hexval((unsigned char)p[1]), lo = hi < 0 ? -1 : hexval((unsigned char)p[2]);
            if (hi < 0 || lo < 0) {
                free(out);
                *why = "malformed percent-escape";
                return NULL;
            }
            if (hi == 0 && lo == 0) {
                free(out);
                *why = "%00 in the path";
                return NULL;
            }
            *o++ = (char)(hi * 16 + lo);
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = 0;
    while (o - out > 1 && o[-1] == '/')
        *--o = 0;
    return out;
}

/* ------------------------------------------------------------------ instance */
static int make_slave(Inst *in)   /* GIL held; 0 on success (Python error set otherwise) */
{
    PyObject *kw = Py_BuildValue("{s:s,s:s,s:n,s:O}", "instance_name", in->name, "resources",
                                 in->resources, "logger", (Py_ssize_t)0, "visible", Py_False);
    PyObject *args = PyTuple_New(0);
    PyObject *obj = (kw && args) ? PyObject_Call(in->cls, args, kw) : NULL;
    Py_XDECREF(kw);
    Py_XDECREF(args);
    if (obj == NULL)
        return -1;
    PyObject *q = PyObject_CallMethod(obj, "_get_log_queue", NULL);
    PyObject *tag = PyUnicode_FromString("kimafmi");
    int bad = q == NULL || tag == NULL || PyObject_SetAttrString(obj, "_fmi_wrapper", tag) != 0;
    Py_XDECREF(tag);
    if (bad) {
        Py_XDECREF(q);
        Py_DECREF(obj);
        return -1;
    }
    Py_XDECREF(in->slave);
    Py_XDECREF(in->queue);
    in->slave = obj;
    in->queue = q;
    return 0;
}

static void clear_strings(Inst *in)
{
    for (size_t i = 0; i < in->n_strings; i++)
        free(in->strings[i]);
    free(in->strings);
    in->strings = NULL;
    in->n_strings = 0;
}

static void free_inst(Inst *in)
{
    if (in == NULL)
        return;
    if (py_ready == 1 && (in->slave || in->cls || in->queue || in->ser_bytes)) {
        PyGILState_STATE g = gil();
        drain(in);
        Py_XDECREF(in->ser_bytes);
        Py_XDECREF(in->queue);
        Py_XDECREF(in->slave);
        Py_XDECREF(in->cls);
        PyGILState_Release(g);
    }
    clear_strings(in);
    for (int i = 0; i < in->n_categories; i++)
        free(in->categories[i]);
    free(in->name);
    free(in->resources);
    free(in);
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String uri,
                                     const fmi2CallbackFunctions *cb, fmi2Boolean visible,
                                     fmi2Boolean logging_on)
{
    const char *why = NULL;
    (void)guid;
    (void)visible;
    Inst *in = calloc(1, sizeof *in);
    if (in == NULL)
        return NULL;
    if (cb != NULL)
        in->cb = *cb;
    in->name = strdup(name ? name : "");
    in->logging_on = logging_on == fmi2True;
    in->last_time = 0.0;
    if (type != fmi2CoSimulation) {
        logmsg(in, fmi2Error, "logStatusError", "fmi2Instantiate: this FMU supports co-simulation only");
        free_inst(in);
        return NULL;
    }
    in->resources = uri_to_path(uri, &why);
    if (in->resources == NULL) {
        logmsg(in, fmi2Error, "logStatusError", "fmi2Instantiate: resource location '%s' refused: %s",
               uri ? uri : "(null)", why);
        free_inst(in);
        return NULL;
    }
    init_resources = in->resources;
    pthread_once(&init_once, init_python);
    if (py_ready != 1) {
        logmsg(in, fmi2Fatal, "logStatusFatal", "fmi2Instantiate: %s", py_error);
        free_inst(in);
        return NULL;
    }
    char path[4200], modname[256] = "";
    snprintf(path, sizeof path, "%s/slavemodule.txt", in->resources);
    FILE *f = fopen(path, "r");
    if (f == NULL || fgets(modname, sizeof modname, f) == NULL) {
        logmsg(in, fmi2Error, "logStatusError", "fmi2Instantiate: cannot read %s", path);
        if (f)
            fclose(f);
        free_inst(in);
        return NULL;
    }
    fclose(f);
    modname[strcspn(modname, "\r\n \t")] = 0;
    PyGILState_STATE g = gil();
    PyObject *fn = PyDict_GetItemString(helpers, "find_class");
    in->cls = fn ? PyObject_CallFunction(fn, "ss", in->resources, modname) : NULL;
    if (in->cls == NULL || make_slave(in) != 0) {
        py_fail(in, "fmi2Instantiate");
        PyGILState_Release(g);
        free_inst(in);
        return NULL;
    }
    drain(in);
    PyGILState_Release(g);
    return in;
}

EXPORT void fmi2FreeInstance(fmi2Component c) { free_inst((Inst *)c); }

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    Inst *in = (Inst *)c;
    if (in == NULL)
        return fmi2Error;
    in->logging_on = on == fmi2True;
    for (int i = 0; i < in->n_categories; i++)
        free(in->categories[i]);
    in->n_categories = 0;
    for (size_t i = 0; i < n && i < MAX_CATEGORIES; i++)
        in->categories[in->n_categories++] = strdup(cats[i]);
    return fmi2OK;
}

/* call slave.<method>(*args) with a format like Py_BuildValue; result discarded */
static fmi2Status call_void(Inst *in, const char *method, const char *where, const char *fmt, ...)
{
    if (in == NULL)
        return fmi2Error;
    PyGILState_STATE g = gil();
    va_list ap;
    va_start(ap, fmt);
    PyObject *args = fmt ? Py_VaBuildValue(fmt, ap) : PyTuple_New(0);
    va_end(ap);
    PyObject *fn = args ? PyObject_GetAttrString(in->slave, method) : NULL;
    PyObject *r = fn ? PyObject_Call(fn, args, NULL) : NULL;
    Py_XDECREF(fn);
    Py_XDECREF(args);
    fmi2Status st = fmi2OK;
    if (r == NULL)
        st = py_fail(in, where);
    else
        drain(in);
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_def, fmi2Real tol, fmi2Real t0,
                                      fmi2Boolean stop_def, fmi2Real stop)
{
    Inst *in = (Inst *)c;
    if (in != NULL)
        in->last_time = t0;
    if (in == NULL)
        return fmi2Error;
    PyGILState_STATE g = gil();
    PyObject *pstop = stop_def ? PyFloat_FromDouble(stop) : Py_NewRef(Py_None);
    PyObject *ptol = tol_def ? PyFloat_FromDouble(tol) : Py_NewRef(Py_None);
    PyObject *r = PyObject_CallMethod(in->slave, "setup_experiment", "dOO", t0, pstop, ptol);
    Py_DECREF(pstop);
    Py_DECREF(ptol);
    fmi2Status st = r ? fmi2OK : py_fail(in, "fmi2SetupExperiment");
    if (r)
        drain(in);
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return call_void((Inst *)c, "enter_initialization_mode", "fmi2EnterInitializationMode", NULL);
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return call_void((Inst *)c, "exit_initialization_mode", "fmi2ExitInitializationMode", NULL);
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    return call_void((Inst *)c, "terminate", "fmi2Terminate", NULL);
}

EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    Inst *in = (Inst *)c;
    if (in == NULL)
        return fmi2Error;
    PyGILState_STATE g = gil();
    drain(in);
    fmi2Status st = make_slave(in) == 0 ? fmi2OK : py_fail(in, "fmi2Reset");
    PyGILState_Release(g);
    return st;
}

/* list of value references (new reference) */
static PyObject *vr_list(const fmi2ValueReference vr[], size_t n)
{
    PyObject *l = PyList_New((Py_ssize_t)n);
    for (size_t i = 0; l != NULL && i < n; i++) {
        PyObject *x = PyLong_FromUnsignedLong(vr[i]);
        if (x == NULL) {
            Py_DECREF(l);
            return NULL;
        }
        PyList_SET_ITEM(l, (Py_ssize_t)i, x);
    }
    return l;
}

enum { T_REAL, T_INT, T_BOOL, T_STRING };

static fmi2Status set_values(Inst *in, const fmi2ValueReference vr[], size_t n, const void *values,
                             int type, const char *method, const char *where)
{
    if (in == NULL)
        return fmi2Error;
    if (n == 0)
        return fmi2OK;
    PyGILState_STATE g = gil();
    PyObject *vrs = vr_list(vr, n), *vals = PyList_New((Py_ssize_t)n), *r = NULL;
    int ok = vrs != NULL && vals != NULL;
    for (size_t i = 0; ok && i < n; i++) {
        PyObject *x;
        switch (type) {
        case T_REAL: x = PyFloat_FromDouble(((const fmi2Real *)values)[i]); break;
        case T_INT: x = PyLong_FromLong(((const fmi2Integer *)values)[i]); break;
        case T_BOOL: x = PyBool_FromLong(((const fmi2Boolean *)values)[i] != fmi2False); break;
        default: {
            const char *s = ((const fmi2String *)values)[i];
            x = PyUnicode_FromString(s ? s : "");
        }
        }
        if (x == NULL)
            ok = 0;
        else
            PyList_SET_ITEM(vals, (Py_ssize_t)i, x);
    }
    if (ok) {
        PyObject *name = type == T_REAL ? Py_NewRef(s_set_real)
                         : type == T_INT ? Py_NewRef(s_set_integer) : PyUnicode_FromString(method);
        PyObject *argv[3] = {in->slave, vrs, vals};
        r = name ? PyObject_VectorcallMethod(name, argv, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL) : NULL;
        Py_XDECREF(name);
    }
    Py_XDECREF(vrs);
    Py_XDECREF(vals);
    fmi2Status st = r ? fmi2OK : py_fail(in, where);
    if (r)
        drain(in);
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

static fmi2Status get_values(Inst *in, const fmi2ValueReference vr[], size_t n, void *values, int type,
                             const char *method, const char *where)
{
    if (in == NULL)
        return fmi2Error;
    if (n == 0)
        return fmi2OK;
    PyGILState_STATE g = gil();
    PyObject *vrs = vr_list(vr, n), *r = NULL, *seq = NULL;
    if (vrs != NULL) {
        PyObject *name = type == T_REAL ? Py_NewRef(s_get_real)
                         : type == T_INT ? Py_NewRef(s_get_integer) : PyUnicode_FromString(method);
        PyObject *argv[2] = {in->slave, vrs};
        r = name ? PyObject_VectorcallMethod(name, argv, 2 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL) : NULL;
        Py_XDECREF(name);
    }
    Py_XDECREF(vrs);
    if (r != NULL)
        seq = PySequence_Fast(r, "the slave's getter did not return a sequence");
    if (seq != NULL && PySequence_Fast_GET_SIZE(seq) != (Py_ssize_t)n) {
        PyErr_Format(PyExc_ValueError, "the slave returned %zd values for %zu value references",
                     PySequence_Fast_GET_SIZE(seq), n);
        Py_CLEAR(seq);
    }
    if (seq != NULL && type == T_STRING)
        clear_strings(in);
    if (seq != NULL && type == T_STRING && (in->strings = calloc(n, sizeof(char *))) == NULL) {
        PyErr_NoMemory();
        Py_CLEAR(seq);
    }
    for (size_t i = 0; seq != NULL && i < n; i++) {
        PyObject *x = PySequence_Fast_GET_ITEM(seq, (Py_ssize_t)i);
        if (type == T_REAL) {
            ((fmi2Real *)values)[i] = PyFloat_AsDouble(x);
        } else if (type == T_INT) {
            long v = PyLong_AsLong(x);
            if (!PyErr_Occurred() && (v > 2147483647L || v < -2147483647L - 1))
                PyErr_Format(PyExc_OverflowError, "value %ld of reference %u does not fit fmi2Integer",
                             v, vr[i]);
            ((fmi2Integer *)values)[i] = (fmi2Integer)v;
        } else if (type == T_BOOL) {
            int b = PyObject_IsTrue(x);
            ((fmi2Boolean *)values)[i] = b > 0 ? fmi2True : fmi2False;
        } else {
            const char *s = PyUnicode_AsUTF8(x);
            if (s != NULL) {
                in->strings[i] = strdup(s);
                in->n_strings = i + 1;
                ((fmi2String *)values)[i] = in->strings[i];
            }
        }
        if (PyErr_Occurred())
            Py_CLEAR(seq);
    }
    fmi2Status st = seq ? fmi2OK : py_fail(in, where);
    if (seq)
        drain(in);
    Py_XDECREF(seq);
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{ return get_values((Inst *)c, vr, n, v, T_REAL, "get_real", "fmi2GetReal"); }
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ return get_values((Inst *)c, vr, n, v, T_INT, "get_integer", "fmi2GetInteger"); }
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ return get_values((Inst *)c, vr, n, v, T_BOOL, "get_boolean", "fmi2GetBoolean"); }
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ return get_values((Inst *)c, vr, n, v, T_STRING, "get_string", "fmi2GetString"); }
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{ return set_values((Inst *)c, vr, n, v, T_REAL, "set_real", "fmi2SetReal"); }
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ return set_values((Inst *)c, vr, n, v, T_INT, "set_integer", "fmi2SetInteger"); }
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ return set_values((Inst *)c, vr, n, v, T_BOOL, "set_boolean", "fmi2SetBoolean"); }
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ return set_values((Inst *)c, vr, n, v, T_STRING, "set_string", "fmi2SetString"); }

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior)
{
    Inst *in = (Inst *)c;
    (void)no_set_prior;
    if (in == NULL)
        return fmi2Error;
    PyGILState_STATE g = gil();
    PyObject *pt = PyFloat_FromDouble(t), *ph = PyFloat_FromDouble(h), *r = NULL;
    if (pt && ph) {
        PyObject *argv[3] = {in->slave, pt, ph};
        r = PyObject_VectorcallMethod(s_do_step, argv, 3 | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
    }
    Py_XDECREF(pt);
    Py_XDECREF(ph);
    fmi2Status st;
    int ok = r ? PyObject_IsTrue(r) : -1;
    if (ok < 0) {
        st = py_fail(in, "fmi2DoStep");
    } else {
        drain(in);
        st = ok ? fmi2OK : fmi2Discard;   /* do_step returned False: step refused, state kept */
        if (ok)
            in->last_time = t + h;
    }
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    logmsg((Inst *)c, fmi2Error, "logStatusError", "fmi2CancelStep: steps are synchronous");
    return fmi2Error;
}

/* ------------------------------------------------------------------ FMU state */
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    Inst *in = (Inst *)c;
    if (in == NULL || state == NULL)
        return fmi2Error;
    PyGILState_STATE g = gil();
    PyObject *s = PyObject_CallMethod(in->slave, "_get_fmu_state", NULL);
    fmi2Status st = s ? fmi2OK : py_fail(in, "fmi2GetFMUstate");
    if (s != NULL) {
        drain(in);
        Py_XDECREF((PyObject *)*state);   /* FMI: a given state is overwritten */
        *state = s;
    }
    PyGILState_Release(g);
    return st;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    Inst *in = (Inst *)c;
    if (in == NULL || state == NULL) {
        logmsg(in, fmi2Error, "logStatusError", "fmi2SetFMUstate: no state given");
        return fmi2Error;
    }
    PyGILState_STATE g = gil();
    PyObject *r = PyObject_CallMethod(in->slave, "_set_fmu_state", "O", (PyObject *)state);
    fmi2Status st = r ? fmi2OK : py_fail(in, "fmi2SetFMUstate");
    if (r)
        drain(in);
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    Inst *in = (Inst *)c;
    if (in == NULL || state == NULL)
        return fmi2Error;
    if (*state != NULL) {
        PyGILState_STATE g = gil();
        if (in->ser_state == *state) {
            Py_CLEAR(in->ser_bytes);
            in->ser_state = NULL;
        }
        Py_DECREF((PyObject *)*state);
        PyGILState_Release(g);
        *state = NULL;
    }
    return fmi2OK;
}

/* bytes of a state through the class's _fmu_state_to_bytes, cached for the following copy */
static PyObject *state_bytes(Inst *in, fmi2FMUstate state)
{
    if (in->ser_state == state && in->ser_bytes != NULL)
        return in->ser_bytes;
    Py_CLEAR(in->ser_bytes);
    in->ser_state = NULL;
    PyObject *b = PyObject_CallMethod(in->cls, "_fmu_state_to_bytes", "O", (PyObject *)state);
    if (b != NULL && !PyBytes_Check(b)) {
        PyErr_SetString(PyExc_TypeError, "_fmu_state_to_bytes did not return bytes");
        Py_CLEAR(b);
    }
    in->ser_bytes = b;
    in->ser_state = b ? state : NULL;
    return b;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    Inst *in = (Inst *)c;
    if (in == NULL || state == NULL || size == NULL)
        return fmi2Error;
    PyGILState_STATE g = gil();
    PyObject *b = state_bytes(in, state);
    fmi2Status st = b ? fmi2OK : py_fail(in, "fmi2SerializedFMUstateSize");
    if (b)
        *size = (size_t)PyBytes_GET_SIZE(b);
    PyGILState_Release(g);
    return st;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte out[], size_t size)
{
    Inst *in = (Inst *)c;
    if (in == NULL || state == NULL)
        return fmi2Error;
    PyGILState_STATE g = gil();
    PyObject *b = state_bytes(in, state);
    fmi2Status st = b ? fmi2OK : py_fail(in, "fmi2SerializeFMUstate");
    if (b != NULL && (size_t)PyBytes_GET_SIZE(b) != size) {
        logmsg(in, fmi2Error, "logStatusError", "fmi2SerializeFMUstate: buffer of %zu bytes, state has %zd",
               size, PyBytes_GET_SIZE(b));
        st = fmi2Error;
    } else if (b != NULL) {
        memcpy(out, PyBytes_AS_STRING(b), size);
    }
    PyGILState_Release(g);
    return st;
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                          fmi2FMUstate *state)
{
    Inst *in = (Inst *)c;
    if (in == NULL || state == NULL || (bytes == NULL && size > 0))
        return fmi2Error;
    PyGILState_STATE g = gil();
    PyObject *b = PyBytes_FromStringAndSize(bytes, (Py_ssize_t)size);
    PyObject *s = b ? PyObject_CallMethod(in->cls, "_fmu_state_from_bytes", "O", b) : NULL;
    Py_XDECREF(b);
    fmi2Status st = s ? fmi2OK : py_fail(in, "fmi2DeSerializeFMUstate");
    if (s != NULL) {
        Py_XDECREF((PyObject *)*state);
        *state = s;
    }
    PyGILState_Release(g);
    return st;
}

/* ------------------------------------------------------------------ not supported / status */
static fmi2Status unsupported(fmi2Component c, const char *what)
{
    logmsg((Inst *)c, fmi2Error, "logStatusError", "%s: not supported by this FMU", what);
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz,
                                               const fmi2Real dv[], fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real v[])
{
    (void)vr; (void)n; (void)order; (void)v;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real v[])
{
    (void)vr; (void)n; (void)order; (void)v;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{
    (void)s; (void)v;
    return unsupported(c, "fmi2GetStatus (no asynchronous steps)");
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    Inst *in = (Inst *)c;
    if (in != NULL && v != NULL && s == fmi2LastSuccessfulTime) {
        *v = in->last_time;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus (only fmi2LastSuccessfulTime)");
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
{
    (void)s; (void)v;
    return unsupported(c, "fmi2GetIntegerStatus");
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
{
    if (c != NULL && v != NULL && s == fmi2Terminated) {
        *v = fmi2False;   /* a refused step (fmi2Discard) can be retried: never terminated */
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetBooleanStatus (only fmi2Terminated)");
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
{
    (void)s; (void)v;
    return unsupported(c, "fmi2GetStringStatus");
}
