/*
 * chost.c - a minimal FMI 2.0 co-simulation host in C, used by tests/test_fmu_hosts.py.
 *
 * It loads <unzipdir>/binaries/linux64/<modelIdentifier>.so with dlopen(RTLD_NOW | RTLD_LOCAL),
 * the way C/C++ FMI tools do (no libpython preloaded, no Python in the process), reads the value
 * references from modelDescription.xml and runs one case; every output line is
 * "<tag> <k> <values...>" with %.17g, so the test can compare it with fmpy to 1e-12.
 *
 *   chost UNZIPDIR settle | two | reset | cycles N | nan | badparam | state | threads
 *   chost UNZIPDIR uri URI...       an instance with each resource URI, one step each
 *   chost UNZIPDIR exit             instantiate, one step, leave main without freeing
 *   chost UNZIPDIR bench N MODE     N steps of setReal(6) + doStep + getReal(15); prints us/step
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef void *Comp;
typedef unsigned int VR;
typedef int Status;
typedef void (*Logger)(void *, const char *, Status, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*alloc)(size_t, size_t);
    void (*free)(void *);
    void (*step_finished)(void *, Status);
    void *env;
} Callbacks;

static struct {
    Comp (*instantiate)(const char *, int, const char *, const char *, const Callbacks *, int, int);
    void (*free_instance)(Comp);
    Status (*setup)(Comp, int, double, double, int, double);
    Status (*enter)(Comp), (*exit_init)(Comp), (*terminate)(Comp), (*reset)(Comp);
    Status (*set_real)(Comp, const VR *, size_t, const double *);
    Status (*get_real)(Comp, const VR *, size_t, double *);
    Status (*set_integer)(Comp, const VR *, size_t, const int *);
    Status (*get_integer)(Comp, const VR *, size_t, int *);
    Status (*do_step)(Comp, double, double, int);
    Status (*get_state)(Comp, void **), (*set_state)(Comp, void *), (*free_state)(Comp, void **);
    Status (*ser_size)(Comp, void *, size_t *), (*serialize)(Comp, void *, char *, size_t);
    Status (*deserialize)(Comp, const char *, size_t, void **);
} F;

static char guid[256], model_id[256], resource_uri[4200], last_log[4096];
static char *md_text;
static const char *IN_NAMES[6] = {"x", "z", "vx", "vy", "vz", "omega"};
static const char *OUT_NAMES[15] = {"Fx", "Fy", "Fz", "My", "Mz", "Rc", "sinkage", "deflection", "slip",
                                    "slip_angle", "contact_length", "theta1", "theta2",
                                    "substitute_radius", "rut_depth"};
static VR vin[6], vout[15];
static const double H = 1e-3, R = 0.531;

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(2);
}

static void logger(void *env, const char *name, Status st, const char *cat, const char *fmt, ...)
{
    va_list ap;
    (void)env;
    va_start(ap, fmt);
    vsnprintf(last_log, sizeof last_log, fmt, ap);
    va_end(ap);
    fprintf(stderr, "[%s] status %d %s: %s\n", name, st, cat ? cat : "-", last_log);
    printf("log %d %s\n", st, last_log);
}

static Callbacks callbacks = {logger, calloc, free, NULL, NULL};

/* ------------------------------------------------------------- modelDescription.xml (attributes only) */
static int attr(const char *start, const char *end, const char *key, char *out, size_t n)
{
    char pat[64];
    snprintf(pat, sizeof pat, " %s=\"", key);
    const char *p = strstr(start, pat);
    if (p == NULL || (end && p > end))
        return 0;
    p += strlen(pat);
    const char *q = strchr(p, '"');
    size_t len = (size_t)(q - p) < n - 1 ? (size_t)(q - p) : n - 1;
    memcpy(out, p, len);
    out[len] = 0;
    return 1;
}

static VR vr_of(const char *name)
{
    char want[128], buf[32];
    snprintf(want, sizeof want, " name=\"%s\"", name);
    for (const char *p = strstr(md_text, "<ScalarVariable"); p; p = strstr(p + 1, "<ScalarVariable")) {
        const char *end = strchr(p, '>');
        const char *hit = strstr(p, want);
        if (hit && hit < end && attr(p, end, "valueReference", buf, sizeof buf))
            return (VR)strtoul(buf, NULL, 10);
    }
    die("variable %s not in modelDescription.xml", name);
    return 0;
}

static void load(const char *dir)
{
    char path[4200];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    FILE *f = fopen(path, "rb");
    if (!f)
        die("cannot open %s", path);
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    md_text = calloc((size_t)n + 1, 1);
    if (fread(md_text, 1, (size_t)n, f) != (size_t)n)
        die("cannot read %s", path);
    fclose(f);
    const char *root = strstr(md_text, "<fmiModelDescription");
    const char *cs = strstr(md_text, "<CoSimulation");
    if (!root || !cs || !attr(root, NULL, "guid", guid, sizeof guid) ||
        !attr(cs, NULL, "modelIdentifier", model_id, sizeof model_id))
        die("no guid / modelIdentifier in %s", path);
    for (int i = 0; i < 6; i++)
        vin[i] = vr_of(IN_NAMES[i]);
    for (int i = 0; i < 15; i++)
        vout[i] = vr_of(OUT_NAMES[i]);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model_id);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib)
        die("dlopen: %s", dlerror());
#define SYM(field, name)                                           \
    do {                                                           \
        *(void **)(&F.field) = dlsym(lib, name);                   \
        if (!F.field)                                              \
            die("missing %s", name);                               \
    } while (0)
    SYM(instantiate, "fmi2Instantiate"); SYM(free_instance, "fmi2FreeInstance");
    SYM(setup, "fmi2SetupExperiment"); SYM(enter, "fmi2EnterInitializationMode");
    SYM(exit_init, "fmi2ExitInitializationMode"); SYM(terminate, "fmi2Terminate");
    SYM(reset, "fmi2Reset"); SYM(set_real, "fmi2SetReal"); SYM(get_real, "fmi2GetReal");
    SYM(set_integer, "fmi2SetInteger"); SYM(get_integer, "fmi2GetInteger"); SYM(do_step, "fmi2DoStep");
    SYM(get_state, "fmi2GetFMUstate"); SYM(set_state, "fmi2SetFMUstate");
    SYM(free_state, "fmi2FreeFMUstate"); SYM(ser_size, "fmi2SerializedFMUstateSize");
    SYM(serialize, "fmi2SerializeFMUstate"); SYM(deserialize, "fmi2DeSerializeFMUstate");
    snprintf(resource_uri, sizeof resource_uri, "file://%s/resources", dir);
}

/* ------------------------------------------------------------- helpers */
typedef struct {
    Comp c;
    double t;
} Tire;

static void check(Status st, Status want, const char *what)
{
    if (st != want)
        die("%s returned %d, expected %d (last log: %s)", what, st, want, last_log);
}

static Tire make(const char *name, const char *uri, int mode, double kphi)
{
    Tire t = {F.instantiate(name, 1, guid, uri ? uri : resource_uri, &callbacks, 0, 1), 0.0};
    if (!t.c)
        die("fmi2Instantiate returned NULL (last log: %s)", last_log);
    check(F.setup(t.c, 0, 0.0, 0.0, 0, 0.0), 0, "setupExperiment");
    check(F.enter(t.c), 0, "enterInitializationMode");
    VR vm = vr_of("mode"), vk = vr_of("kphi");
    check(F.set_integer(t.c, &vm, 1, &mode), 0, "setInteger(mode)");
    if (kphi > 0)
        check(F.set_real(t.c, &vk, 1, &kphi), 0, "setReal(kphi)");
    check(F.exit_init(t.c), 0, "exitInitializationMode");
    return t;
}

static Status step(Tire *t, const double in[6], double out[15])
{
    check(F.set_real(t->c, vin, 6, in), 0, "setReal");
    Status st = F.do_step(t->c, t->t, H, 1);
    if (st == 0)
        t->t += H;
    check(F.get_real(t->c, vout, 15, out), 0, "getReal");
    return st;
}

static void print(const char *tag, int k, const double out[15])
{
    printf("%s %d", tag, k);
    for (int i = 0; i < 15; i++)
        printf(" %.17g", out[i]);
    printf("\n");
}

static void finish(Tire *t)
{
    check(F.terminate(t->c), 0, "terminate");
    F.free_instance(t->c);
}

/* the rows of docs: a wheel lowered with vz = -gain (load - Fz) / load, then rolled at slip 0.2 */
static void settle_and_roll(Tire *t, const char *tag, int n_settle, int n_roll)
{
    double z = R, x = 0.0, fz = 0.0, load = 30e3, in[6], out[15];
    for (int k = 0; k < n_settle + n_roll; k++) {
        double vx = k < n_settle ? 0.0 : 1.0, vz = -0.5 * (load - fz) / load;
        double omega = vx / (R * 0.8);
        in[0] = x; in[1] = z; in[2] = vx; in[3] = k < n_settle ? 0.0 : 0.05; in[4] = vz; in[5] = omega;
        step(t, in, out);
        fz = out[2];
        z += vz * H;
        x += vx * H;
        print(tag, k, out);
    }
}

/* open-loop rolling rows: wavy height, slip 0.2, small slip angle */
static void roll_row(int k, double shift, double in[6])
{
    in[0] = k * H; in[1] = R - 0.03 + shift + 0.005 * sin(k / 20.0); in[2] = 1.0; in[3] = 0.05;
    in[4] = 0.25 * cos(k / 20.0); in[5] = 1.0 / (0.8 * R);
}

typedef struct {
    Tire *t;
    int k0, n;
} Chunk;

static void *run_chunk(void *arg)
{
    Chunk *ch = arg;
    double in[6], out[15];
    for (int k = ch->k0; k < ch->k0 + ch->n; k++) {
        roll_row(k, 0.0, in);
        step(ch->t, in, out);
        print("thr", k, out);
    }
    return NULL;
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv)
{
    if (argc < 3)
        die("usage: chost UNZIPDIR CASE [ARGS]");
    setvbuf(stdout, NULL, _IOLBF, 0);
    load(argv[1]);
    const char *c = argv[2];
    double in[6], out[15];
    if (strcmp(c, "settle") == 0) {
        Tire t = make("settle", NULL, 1, 0);
        settle_and_roll(&t, "s", 1500, 500);
        finish(&t);
    } else if (strcmp(c, "two") == 0) {   /* interleaved instances with different parameters */
        Tire a = make("a", NULL, 0, 0), b = make("b", NULL, 1, 2.0e6);
        for (int k = 0; k < 300; k++) {
            roll_row(k, 0.0, in);
            step(&b, (roll_row(k, 0.01, in), in), out);
            print("b", k, out);
            roll_row(k, 0.0, in);
            step(&a, in, out);
            print("a", k, out);
        }
        finish(&a);
        finish(&b);
    } else if (strcmp(c, "reset") == 0) {
        Tire t = make("reset", NULL, 1, 0);
        for (int pass = 0; pass < 2; pass++) {
            for (int k = 0; k < 200; k++) {
                roll_row(k, 0.0, in);
                step(&t, in, out);
                print(pass ? "r1" : "r0", k, out);
            }
            check(F.reset(t.c), 0, "reset");
            int mode = 1;
            VR vm = vr_of("mode");
            t.t = 0.0;
            check(F.setup(t.c, 0, 0.0, 0.0, 0, 0.0), 0, "setupExperiment");
            check(F.enter(t.c), 0, "enterInitializationMode");
            check(F.set_integer(t.c, &vm, 1, &mode), 0, "setInteger(mode)");
            check(F.exit_init(t.c), 0, "exitInitializationMode");
        }
        finish(&t);
    } else if (strcmp(c, "cycles") == 0) {
        int n = argc > 3 ? atoi(argv[3]) : 20;
        for (int i = 0; i < n; i++) {
            Tire t = make("cycle", NULL, 1, 0);
            for (int k = 0; k < 5; k++) {
                roll_row(k, 0.0, in);
                step(&t, in, out);
            }
            print("cyc", i, out);
            finish(&t);
        }
    } else if (strcmp(c, "nan") == 0) {
        Tire t = make("nan", NULL, 1, 0);
        for (int k = 0; k < 11; k++) {
            roll_row(k, 0.0, in);
            if (k == 10) {
                double good = in[1];
                in[1] = NAN;
                Status st = step(&t, in, out);
                printf("nanstatus %d\n", st);
                print("held", k, out);
                in[1] = good;
            }
            step(&t, in, out);
            print("n", k, out);
        }
        finish(&t);
    } else if (strcmp(c, "badparam") == 0) {
        Comp x = F.instantiate("bad", 1, guid, resource_uri, &callbacks, 0, 0);
        double r = -0.5;
        VR vr = vr_of("r");
        check(F.setup(x, 0, 0.0, 0.0, 0, 0.0), 0, "setupExperiment");
        check(F.enter(x), 0, "enterInitializationMode");
        check(F.set_real(x, &vr, 1, &r), 0, "setReal(r)");
        printf("exitstatus %d\n", F.exit_init(x));
        F.free_instance(x);
    } else if (strcmp(c, "state") == 0) {
        Tire t = make("state", NULL, 1, 0);
        void *s = NULL, *s2 = NULL;
        for (int k = 0; k < 100; k++)
            step(&t, (roll_row(k, -0.01, in), in), out);
        check(F.get_state(t.c, &s), 0, "getFMUstate");
        size_t n = 0;
        check(F.ser_size(t.c, s, &n), 0, "serializedFMUstateSize");
        char *buf = malloc(n);
        check(F.serialize(t.c, s, buf, n), 0, "serializeFMUstate");
        double t0 = t.t;
        for (int pass = 0; pass < 3; pass++) {
            if (pass == 1)
                check(F.set_state(t.c, s), 0, "setFMUstate");
            if (pass == 2) {
                check(F.deserialize(t.c, buf, n, &s2), 0, "deSerializeFMUstate");
                check(F.set_state(t.c, s2), 0, "setFMUstate(deserialised)");
            }
            t.t = t0;
            for (int k = 0; k < 50; k++) {
                roll_row(k + 30, 0.0, in);
                step(&t, in, out);
                print(pass == 0 ? "st0" : pass == 1 ? "st1" : "st2", k, out);
            }
        }
        check(F.free_state(t.c, &s), 0, "freeFMUstate");
        check(F.free_state(t.c, &s2), 0, "freeFMUstate");
        free(buf);
        finish(&t);
    } else if (strcmp(c, "threads") == 0) {   /* one instance, stepped from 4 threads in turn */
        Tire t = make("threads", NULL, 1, 0);
        for (int i = 0; i < 4; i++) {
            Chunk ch = {&t, 50 * i, 50};
            pthread_t th;
            pthread_create(&th, NULL, run_chunk, &ch);
            pthread_join(th, NULL);
        }
        finish(&t);
    } else if (strcmp(c, "uri") == 0 && argc > 3) {   /* one instance per URI given */
        for (int i = 3; i < argc; i++) {
        Comp x = F.instantiate("uri", 1, guid, argv[i], &callbacks, 0, 0);
        printf("instance %d %s\n", i - 3, x ? "ok" : "NULL");
        if (x) {
            Tire t = {x, 0.0};
            check(F.setup(x, 0, 0.0, 0.0, 0, 0.0), 0, "setupExperiment");
            check(F.enter(x), 0, "enterInitializationMode");
            check(F.exit_init(x), 0, "exitInitializationMode");
            roll_row(0, 0.0, in);
            step(&t, in, out);
            print("u", i - 3, out);
            finish(&t);
        }
        }
    } else if (strcmp(c, "exit") == 0) {
        Tire t = make("exit", NULL, 1, 0);
        roll_row(0, 0.0, in);
        step(&t, in, out);
        print("e", 0, out);
        return 0;   /* no terminate/free: the process exits with the instance alive */
    } else if (strcmp(c, "bench") == 0 && argc > 4) {
        int n = atoi(argv[3]);
        Tire t = make("bench", NULL, atoi(argv[4]), 0);
        for (int k = 0; k < 200; k++)
            step(&t, (roll_row(k, -0.01, in), in), out);
        double best = 1e9;
        for (int rep = 0; rep < 5; rep++) {
            double t0 = now();
            for (int k = 0; k < n; k++) {
                roll_row(k, -0.01, in);
                F.set_real(t.c, vin, 6, in);
                F.do_step(t.c, t.t, H, 1);
                F.get_real(t.c, vout, 15, out);
                t.t += H;
            }
            double us = 1e6 * (now() - t0) / n;
            best = us < best ? us : best;
            printf("rep %d %.3f\n", rep, us);
        }
        printf("bench_us %.3f\n", best);
        finish(&t);
    } else {
        die("unknown case %s", c);
    }
    return 0;
}
