/* Real-time runner: the native catenary FMU and the native pantograph FMU (each loaded by dlopen,
 * driven through the FMI 2.0 API only) in a closed loop, on a periodic schedule.
 *
 *   rt_runner INPUT
 *
 * INPUT is a text file written by orchestrator/rtbench/__init__.py, one `key value...` per line:
 * where each FMU is unpacked (`fmu_dir`, `model_identifier`, `guid`; the pantograph's with `pan_`),
 * their value references, the parameters to set (`real|integer|boolean|string VR VALUE` for the
 * catenary, `pan_real|pan_integer|pan_boolean VR VALUE` for the pantograph, set in file order),
 * the period, the number of steps, the CPU and priority to ask for, and the output files.
 *
 * Coupling (as orchestrator/cosim/master.py, Gauss-Seidel, catenary first): the catenary steps t -> t+h
 * holding the strip forces of time t, then the pantograph steps holding the wire height of time t+h
 * (its extrapolate_wire = false, set by the input file), and its forces go back to the catenary.
 * At initialisation the catenary starts unloaded, the pantograph at static equilibrium on the wire
 * the catenary reports, and its forces are the catenary's first inputs. With `vr_contact2` and
 * `pan_vr_strip2` lines (both FMUs declare the second wire) the same holds for wire 2: contact[k].z2,
 * vz2 go to strip[k].z_wire2, vz_wire2 in the same calls, strip[k].force2 back to contact[k].force2.
 *
 * Schedule: step n is released at T0 + n h (clock_nanosleep on CLOCK_MONOTONIC, TIMER_ABSTIME) and
 * its deadline is the next release. Per step it records the wake-up latency (the time the thread
 * woke minus the release time) and the compute time (release of the work to its end). A step that
 * ends after its deadline is a missed deadline; the schedule then skips the releases already past
 * (counted as skipped periods) instead of running late steps back to back.
 * Memory locking (mlockall), SCHED_FIFO and the CPU affinity are asked for before the loop; what the
 * system refused is written to the report with the error, and the run goes on without it.
 *
 * Outputs: SAMPLES (int64 wake-up ns[steps], then int64 compute ns[steps]), TRACE (per step: time,
 * x_train, then per contact force, z, vz; float64; asking for it adds one fmi2GetReal to each step's
 * compute time), REPORT (JSON). Nothing is written to a file during the loop. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <sched.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/utsname.h>
#include <time.h>

#include "fmi2Functions.h"

#define MAX_PARAMS 128
#define LINE 4096
#define MAX_STRIPS 2

typedef struct {
    char kind;  /* r i b s */
    fmi2ValueReference vr;
    double num;
    char str[256];
} param;

/* one FMU: where it is unpacked and the parameters to set */
typedef struct {
    char dir[LINE], model_identifier[256], guid[256];
    param params[MAX_PARAMS];
    int n_params;
} fmu_input;

typedef struct {
    fmu_input cat, pan;
    char samples[LINE], trace[LINE], report[LINE];
    double period, speed;
    long steps;
    int realtime, cpu, priority, lock_memory;
    int n_contacts;
    fmi2ValueReference vr_speed, vr_x_train, vr_force[MAX_STRIPS], vr_z[MAX_STRIPS], vr_vz[MAX_STRIPS];
    /* the pantograph's: speed, and per strip z_wire, vz_wire, force, in_contact */
    fmi2ValueReference pvr_speed, pvr_z_wire[MAX_STRIPS], pvr_vz_wire[MAX_STRIPS], pvr_force[MAX_STRIPS],
        pvr_in_contact[MAX_STRIPS];
    int n_pan_strips;
    /* the second wire (contact[k].z2, vz2, force2 and strip[s].z_wire2, vz_wire2, force2), when both FMUs declare
     * it: W = 2 wires coupled, else 1 */
    fmi2ValueReference vr_force2[MAX_STRIPS], vr_z2[MAX_STRIPS], vr_vz2[MAX_STRIPS], pvr_z_wire2[MAX_STRIPS],
        pvr_vz_wire2[MAX_STRIPS], pvr_force2[MAX_STRIPS];
    int n_wire2, n_pan_wire2;
} input;

static char fmu_message[1024] = "";

/* FMI 2.0 logger: (env, instance name, status, category, message, ...) */
static void fmi_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                       fmi2String message, ...) {
    va_list ap;
    (void)env;
    (void)category;
    va_start(ap, message);
    vsnprintf(fmu_message, sizeof(fmu_message), message ? message : "", ap);
    va_end(ap);
    if (status >= fmi2Warning) fprintf(stderr, "%s: %s\n", name ? name : "fmu", fmu_message);
}

static int die(const char *fmt, ...) {
    va_list ap;
    fputs("error: ", stderr);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    return 2;
}

/* `VR VALUE` of a parameter line for fmu; kind is r, i, b or s */
static int add_param(fmu_input *fmu, char kind, const char *val, const char *path, int lineno) {
    param *p;
    unsigned vr;
    int o2 = 0;
    if (fmu->n_params >= MAX_PARAMS) return die("%s:%d: more than %d parameters", path, lineno, MAX_PARAMS);
    p = &fmu->params[fmu->n_params++];
    if (sscanf(val, "%u %n", &vr, &o2) != 1) return die("%s:%d: a parameter needs a value reference", path, lineno);
    p->kind = kind;
    p->vr = vr;
    p->num = strtod(val + o2, NULL);
    snprintf(p->str, sizeof(p->str), "%s", val + o2);
    return 0;
}

static int read_input(const char *path, input *in) {
    FILE *f = fopen(path, "r");
    char line[LINE], key[64];
    int lineno = 0;
    if (!f) return die("cannot open the input file %s: %s", path, strerror(errno));
    memset(in, 0, sizeof(*in));
    in->cpu = -1;
    while (fgets(line, sizeof(line), f)) {
        char *val;
        int off = 0;
        lineno++;
        line[strcspn(line, "\n")] = '\0';
        if (line[0] == '\0' || line[0] == '#') continue;
        if (sscanf(line, "%63s %n", key, &off) != 1) continue;
        val = line + off;
#define IS(k) (strcmp(key, k) == 0)
        if (IS("fmu_dir")) snprintf(in->cat.dir, sizeof(in->cat.dir), "%s", val);
        else if (IS("model_identifier")) snprintf(in->cat.model_identifier, sizeof(in->cat.model_identifier), "%s", val);
        else if (IS("guid")) snprintf(in->cat.guid, sizeof(in->cat.guid), "%s", val);
        else if (IS("pan_fmu_dir")) snprintf(in->pan.dir, sizeof(in->pan.dir), "%s", val);
        else if (IS("pan_model_identifier")) snprintf(in->pan.model_identifier, sizeof(in->pan.model_identifier), "%s", val);
        else if (IS("pan_guid")) snprintf(in->pan.guid, sizeof(in->pan.guid), "%s", val);
        else if (IS("samples")) snprintf(in->samples, sizeof(in->samples), "%s", val);
        else if (IS("trace")) snprintf(in->trace, sizeof(in->trace), "%s", val);
        else if (IS("report")) snprintf(in->report, sizeof(in->report), "%s", val);
        else if (IS("period")) in->period = strtod(val, NULL);
        else if (IS("steps")) in->steps = strtol(val, NULL, 10);
        else if (IS("speed")) in->speed = strtod(val, NULL);
        else if (IS("realtime")) in->realtime = atoi(val);
        else if (IS("lock_memory")) in->lock_memory = atoi(val);
        else if (IS("cpu")) in->cpu = atoi(val);
        else if (IS("priority")) in->priority = atoi(val);
        else if (IS("n_contacts")) in->n_contacts = atoi(val);
        else if (IS("vr_speed")) in->vr_speed = (fmi2ValueReference)strtoul(val, NULL, 10);
        else if (IS("vr_x_train")) in->vr_x_train = (fmi2ValueReference)strtoul(val, NULL, 10);
        else if (IS("pan_vr_speed")) in->pvr_speed = (fmi2ValueReference)strtoul(val, NULL, 10);
        else if (IS("vr_contact")) {  /* k force z vz */
            unsigned k, a, b, c;
            if (sscanf(val, "%u %u %u %u", &k, &a, &b, &c) != 4 || k < 1 || k > MAX_STRIPS)
                return die("%s:%d: vr_contact needs k (1..%d) and the force, z, vz references", path, lineno,
                           MAX_STRIPS);
            in->vr_force[k - 1] = a;
            in->vr_z[k - 1] = b;
            in->vr_vz[k - 1] = c;
        } else if (IS("vr_contact2")) {  /* k force2 z2 vz2 */
            unsigned k, a, b, c;
            if (sscanf(val, "%u %u %u %u", &k, &a, &b, &c) != 4 || k < 1 || k > MAX_STRIPS)
                return die("%s:%d: vr_contact2 needs k (1..%d) and the force2, z2, vz2 references", path, lineno,
                           MAX_STRIPS);
            in->vr_force2[k - 1] = a;
            in->vr_z2[k - 1] = b;
            in->vr_vz2[k - 1] = c;
            if ((int)k > in->n_wire2) in->n_wire2 = (int)k;
        } else if (IS("pan_vr_strip2")) {  /* s z_wire2 vz_wire2 force2 */
            unsigned k, a, b, c;
            if (sscanf(val, "%u %u %u %u", &k, &a, &b, &c) != 4 || k < 1 || k > MAX_STRIPS)
                return die("%s:%d: pan_vr_strip2 needs s (1..%d) and the z_wire2, vz_wire2, force2 references", path,
                           lineno, MAX_STRIPS);
            in->pvr_z_wire2[k - 1] = a;
            in->pvr_vz_wire2[k - 1] = b;
            in->pvr_force2[k - 1] = c;
            if ((int)k > in->n_pan_wire2) in->n_pan_wire2 = (int)k;
        } else if (IS("pan_vr_strip")) {  /* s z_wire vz_wire force in_contact */
            unsigned k, a, b, c, d;
            if (sscanf(val, "%u %u %u %u %u", &k, &a, &b, &c, &d) != 5 || k < 1 || k > MAX_STRIPS)
                return die("%s:%d: pan_vr_strip needs s (1..%d) and the z_wire, vz_wire, force, in_contact references",
                           path, lineno, MAX_STRIPS);
            in->pvr_z_wire[k - 1] = a;
            in->pvr_vz_wire[k - 1] = b;
            in->pvr_force[k - 1] = c;
            in->pvr_in_contact[k - 1] = d;
            if ((int)k > in->n_pan_strips) in->n_pan_strips = (int)k;
        } else if (IS("real") || IS("integer") || IS("boolean") || IS("string")) {
            if (add_param(&in->cat, key[0], val, path, lineno)) return 2;
        } else if (IS("pan_real") || IS("pan_integer") || IS("pan_boolean") || IS("pan_string")) {
            if (add_param(&in->pan, key[4], val, path, lineno)) return 2;
        }
        else {
            fclose(f);
            return die("%s:%d: unknown key %s", path, lineno, key);
        }
#undef IS
    }
    fclose(f);
    if (!(in->period > 0) || in->steps < 1 || in->n_contacts < 1 || in->n_contacts > MAX_STRIPS ||
        in->n_contacts != in->n_pan_strips || !in->cat.dir[0] || !in->pan.dir[0] || !in->report[0])
        return die("%s: period = %g s, steps = %ld, n_contacts = %d, pantograph strips = %d: need period > 0, steps >= 1, "
                   "one contact per strip (1..%d), fmu_dir, pan_fmu_dir and report", path, in->period, in->steps,
                   in->n_contacts, in->n_pan_strips, MAX_STRIPS);
    return 0;
}

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static struct timespec to_ts(int64_t ns) {
    struct timespec ts;
    ts.tv_sec = (time_t)(ns / 1000000000LL);
    ts.tv_nsec = (long)(ns % 1000000000LL);
    return ts;
}

static void json_str(FILE *f, const char *s) {
    fputc('"', f);
    for (; *s; s++) {
        if (*s == '"' || *s == '\\') fprintf(f, "\\%c", *s);
        else if ((unsigned char)*s < 0x20) fprintf(f, "\\u%04x", *s);
        else fputc(*s, f);
    }
    fputc('"', f);
}

static void cpu_model(char *out, size_t n) {
    FILE *f = fopen("/proc/cpuinfo", "r");
    char line[512];
    snprintf(out, n, "unknown");
    if (!f) return;
    while (fgets(line, sizeof(line), f)) {
        if (strncmp(line, "model name", 10) == 0) {
            char *c = strchr(line, ':');
            if (c) {
                c++;
                while (*c == ' ') c++;
                c[strcspn(c, "\n")] = '\0';
                snprintf(out, n, "%s", c);
            }
            break;
        }
    }
    fclose(f);
}

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2DoStepTYPE *do_step;
    fmi2GetRealTYPE *get_real;
    fmi2GetBooleanTYPE *get_boolean;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2SetStringTYPE *set_string;
    fmi2TerminateTYPE *terminate;
} api;

#define SYM(field, name)                                                        \
    do {                                                                        \
        a->field = (name##TYPE *)dlsym(lib, #name);                             \
        if (!a->field) return die("%s: no symbol %s", path, #name);             \
    } while (0)

static int load(void *lib, const char *path, api *a) {
    SYM(instantiate, fmi2Instantiate);
    SYM(free_instance, fmi2FreeInstance);
    SYM(setup, fmi2SetupExperiment);
    SYM(enter, fmi2EnterInitializationMode);
    SYM(exit_init, fmi2ExitInitializationMode);
    SYM(do_step, fmi2DoStep);
    SYM(get_real, fmi2GetReal);
    SYM(get_boolean, fmi2GetBoolean);
    SYM(set_real, fmi2SetReal);
    SYM(set_integer, fmi2SetInteger);
    SYM(set_boolean, fmi2SetBoolean);
    SYM(set_string, fmi2SetString);
    SYM(terminate, fmi2Terminate);
    return 0;
}

/* Touch a stack region before the loop: with memory locked, its pages are then resident and the
 * loop's deeper calls (the FMU's step) take no page fault on the stack. */
static void prefault_stack(void) {
    volatile unsigned char buf[256 * 1024];
    size_t i;
    for (i = 0; i < sizeof(buf); i += 4096) buf[i] = 0;
}

typedef struct {
    int ok;
    char error[160];
} permit;

static void refused(permit *p, const char *what) {
    p->ok = 0;
    snprintf(p->error, sizeof(p->error), "%s: %s", what, strerror(errno));
}

/* Load an unpacked FMU's linux64 binary, instantiate it, set up the experiment and its parameters
 * (in file order). NULL after a message on stderr. */
static fmi2Component open_fmu(const fmu_input *fmu, const char *name, api *a, const fmi2CallbackFunctions *cb,
                              double stop) {
    char lib_path[LINE + 300], uri[LINE + 32];
    void *lib;
    fmi2Component c;
    int k;
    snprintf(lib_path, sizeof(lib_path), "%s/binaries/linux64/%s.so", fmu->dir, fmu->model_identifier);
    lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        die("cannot load %s: %s", lib_path, dlerror());
        return NULL;
    }
    if (load(lib, lib_path, a)) return NULL;
    snprintf(uri, sizeof(uri), "file://%s/resources", fmu->dir);
    c = a->instantiate(name, fmi2CoSimulation, fmu->guid, uri, cb, fmi2False, fmi2False);
    if (!c) {
        die("%s: fmi2Instantiate failed: %s", name, fmu_message);
        return NULL;
    }
    if (a->setup(c, fmi2False, 0.0, 0.0, fmi2True, stop) > fmi2Warning) {
        die("%s: fmi2SetupExperiment failed: %s", name, fmu_message);
        return NULL;
    }
    for (k = 0; k < fmu->n_params; k++) {
        const param *p = &fmu->params[k];
        fmi2Status s;
        if (p->kind == 'r') s = a->set_real(c, &p->vr, 1, &p->num);
        else if (p->kind == 'i') {
            fmi2Integer v = (fmi2Integer)p->num;
            s = a->set_integer(c, &p->vr, 1, &v);
        } else if (p->kind == 'b') {
            fmi2Boolean v = p->num != 0.0;
            s = a->set_boolean(c, &p->vr, 1, &v);
        } else {
            fmi2String v = p->str;
            s = a->set_string(c, &p->vr, 1, &v);
        }
        if (s > fmi2Warning) {
            die("%s: setting parameter of value reference %u to %s failed: %s", name, p->vr, p->str, fmu_message);
            return NULL;
        }
    }
    return c;
}

int main(int argc, char **argv) {
    static input in;
    char err[1400] = "", cpu[256];
    api a = {0}, pa = {0};
    fmi2Component c, pc;
    fmi2CallbackFunctions cb = {fmi_logger, calloc, free, NULL, NULL};
    /* per wire w (0, 1) and contact point k: z, vz at 2 (w K + k); the pantograph's forces at w K + k */
    double zv[4 * MAX_STRIPS], forces[2 * MAX_STRIPS];
    double x_train = 0.0;
    fmi2ValueReference vr_zv[4 * MAX_STRIPS], vr_in[1 + 2 * MAX_STRIPS], pvr_in[1 + 4 * MAX_STRIPS],
        pvr_forces[2 * MAX_STRIPS];
    double in_vals[1 + 2 * MAX_STRIPS], pin_vals[1 + 4 * MAX_STRIPS];
    int W, KW;
    fmi2Boolean touching[MAX_STRIPS], touched[MAX_STRIPS];
    long losses = 0;
    int64_t *wake, *compute, period_ns, t0, release;
    double *trace = NULL;
    long n, done = 0, missed = 0, skipped = 0;
    int k, K, trace_cols;
    permit p_lock = {1, ""}, p_fifo = {1, ""}, p_cpu = {1, ""};
    const char *status = "completed";
    struct utsname un;
    FILE *f;

    if (argc != 2) {
        fprintf(stderr, "usage: %s INPUT\n", argv[0]);
        return 1;
    }
    if (read_input(argv[1], &in)) return 2;
    K = in.n_contacts;
    if ((in.n_wire2 && in.n_wire2 != K) || (in.n_pan_wire2 && in.n_pan_wire2 != K) ||
        (in.n_wire2 > 0) != (in.n_pan_wire2 > 0))
        return die("%s: the second wire needs vr_contact2 and pan_vr_strip2 for each of the %d contact points (%d, %d)",
                   argv[1], K, in.n_wire2, in.n_pan_wire2);
    W = in.n_wire2 ? 2 : 1;
    KW = K * W;
    period_ns = (int64_t)(in.period * 1e9 + 0.5);

    /* ---- the FMUs: load, instantiate, parameters, initialisation ----------------------------- */
    if (!(c = open_fmu(&in.cat, "catenary", &a, &cb, in.steps * in.period))) return 2;
    if (!(pc = open_fmu(&in.pan, "pantograph", &pa, &cb, in.steps * in.period))) return 2;
    /* the catenary starts unloaded; the pantograph then starts on the wire it reports */
    vr_in[0] = in.vr_speed;
    in_vals[0] = in.speed;
    pvr_in[0] = in.pvr_speed;
    pin_vals[0] = in.speed;
    for (k = 0; k < K; k++) {
        vr_in[1 + k] = in.vr_force[k];
        in_vals[1 + k] = 0.0;
        vr_zv[2 * k] = in.vr_z[k];
        vr_zv[2 * k + 1] = in.vr_vz[k];
        pvr_in[1 + 2 * k] = in.pvr_z_wire[k];
        pvr_in[2 + 2 * k] = in.pvr_vz_wire[k];
        pvr_forces[k] = in.pvr_force[k];
        if (W == 2) {
            vr_in[1 + K + k] = in.vr_force2[k];
            in_vals[1 + K + k] = 0.0;
            vr_zv[2 * (K + k)] = in.vr_z2[k];
            vr_zv[2 * (K + k) + 1] = in.vr_vz2[k];
            pvr_in[1 + 2 * (K + k)] = in.pvr_z_wire2[k];
            pvr_in[2 + 2 * (K + k)] = in.pvr_vz_wire2[k];
            pvr_forces[K + k] = in.pvr_force2[k];
        }
    }
    if (a.set_real(c, vr_in, (size_t)(1 + KW), in_vals) > fmi2Warning) return die("fmi2SetReal (inputs) failed: %s",
                                                                                 fmu_message);
    if (a.enter(c) > fmi2Warning || a.exit_init(c) > fmi2Warning) return die("catenary initialisation failed: %s",
                                                                             fmu_message);
    if (a.get_real(c, vr_zv, (size_t)(2 * KW), zv) > fmi2Warning) return die("fmi2GetReal failed: %s", fmu_message);
    for (k = 0; k < 2 * KW; k++) pin_vals[1 + k] = zv[k];
    if (pa.set_real(pc, pvr_in, (size_t)(1 + 2 * KW), pin_vals) > fmi2Warning)
        return die("pantograph fmi2SetReal (inputs) failed: %s", fmu_message);
    if (pa.enter(pc) > fmi2Warning || pa.exit_init(pc) > fmi2Warning)
        return die("pantograph initialisation failed: %s", fmu_message);
    if (pa.get_real(pc, pvr_forces, (size_t)KW, forces) > fmi2Warning ||
        pa.get_boolean(pc, in.pvr_in_contact, (size_t)K, touched) > fmi2Warning)
        return die("pantograph fmi2GetReal failed: %s", fmu_message);
    for (k = 0; k < KW; k++) in_vals[1 + k] = forces[k];
    if (a.set_real(c, vr_in, (size_t)(1 + KW), in_vals) > fmi2Warning) return die("fmi2SetReal failed: %s", fmu_message);

    /* ---- buffers, touched before the loop so no page fault falls into it --------------------- */
    wake = calloc((size_t)in.steps, sizeof(int64_t));
    compute = calloc((size_t)in.steps, sizeof(int64_t));
    trace_cols = 2 + 3 * K;
    if (in.trace[0]) trace = calloc((size_t)in.steps * (size_t)trace_cols, sizeof(double));
    if (!wake || !compute || (in.trace[0] && !trace)) return die("cannot allocate the sample buffers (%ld steps)",
                                                                 in.steps);
    memset(wake, 0, (size_t)in.steps * sizeof(int64_t));
    memset(compute, 0, (size_t)in.steps * sizeof(int64_t));
    if (trace) memset(trace, 0, (size_t)in.steps * (size_t)trace_cols * sizeof(double));

    /* ---- what the system permits ------------------------------------------------------------- */
    if (in.lock_memory && mlockall(MCL_CURRENT | MCL_FUTURE) != 0) refused(&p_lock, "mlockall");
    if (!in.lock_memory) {
        p_lock.ok = 0;
        snprintf(p_lock.error, sizeof(p_lock.error), "not asked for");
    }
    if (in.cpu >= 0) {
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(in.cpu, &set);
        if (sched_setaffinity(0, sizeof(set), &set) != 0) refused(&p_cpu, "sched_setaffinity");
    } else {
        p_cpu.ok = 0;
        snprintf(p_cpu.error, sizeof(p_cpu.error), "not asked for");
    }
    if (in.priority > 0) {
        struct sched_param sp;
        memset(&sp, 0, sizeof(sp));
        sp.sched_priority = in.priority;
        if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) refused(&p_fifo, "sched_setscheduler(SCHED_FIFO)");
    } else {
        p_fifo.ok = 0;
        snprintf(p_fifo.error, sizeof(p_fifo.error), "not asked for");
    }

    prefault_stack();

    /* ---- the periodic loop ------------------------------------------------------------------- */
    t0 = now_ns() + 10000000LL;  /* first release 10 ms ahead */
    release = t0;
    for (n = 0; n < in.steps; n++) {
        int64_t woke, end;
        double t = n * in.period;
        if (in.realtime) {
            struct timespec ts = to_ts(release);
            while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
            }
        }
        woke = now_ns();
        if (!in.realtime) release = woke;
        if (a.do_step(c, t, in.period, fmi2True) > fmi2Warning) {
            snprintf(err, sizeof(err), "catenary fmi2DoStep at step %ld (t = %.6g s): %s", n, t, fmu_message);
            status = "error";
            break;
        }
        if (a.get_real(c, vr_zv, (size_t)(2 * KW), zv) > fmi2Warning) {
            snprintf(err, sizeof(err), "catenary fmi2GetReal at step %ld: %s", n, fmu_message);
            status = "error";
            break;
        }
        for (k = 0; k < 2 * KW; k++) pin_vals[1 + k] = zv[k];
        if (pa.set_real(pc, pvr_in, (size_t)(1 + 2 * KW), pin_vals) > fmi2Warning ||
            pa.do_step(pc, t, in.period, fmi2True) > fmi2Warning ||
            pa.get_real(pc, pvr_forces, (size_t)KW, forces) > fmi2Warning ||
            pa.get_boolean(pc, in.pvr_in_contact, (size_t)K, touching) > fmi2Warning) {
            snprintf(err, sizeof(err), "pantograph step %ld (t = %.6g s): %s", n, t, fmu_message);
            status = "error";
            break;
        }
        for (k = 0; k < KW; k++) in_vals[1 + k] = forces[k];
        for (k = 0; k < K; k++) {
            if (touched[k] && !touching[k]) losses++;
            touched[k] = touching[k];
        }
        if (a.set_real(c, vr_in, (size_t)(1 + KW), in_vals) > fmi2Warning) {
            snprintf(err, sizeof(err), "catenary fmi2SetReal at step %ld: %s", n, fmu_message);
            status = "error";
            break;
        }
        if (trace) {
            double *row = trace + n * trace_cols;
            if (a.get_real(c, &in.vr_x_train, 1, &x_train) > fmi2Warning) x_train = 0.0 / 0.0;
            row[0] = (n + 1) * in.period;
            row[1] = x_train;
            for (k = 0; k < K; k++) {
                row[2 + 3 * k] = forces[k];
                row[3 + 3 * k] = zv[2 * k];
                row[4 + 3 * k] = zv[2 * k + 1];
            }
        }
        end = now_ns();
        wake[n] = woke - release;
        compute[n] = end - woke;
        done = n + 1;
        release += period_ns;
        if (in.realtime && end > release) {
            missed++;
            while (release < end) {  /* releases already past are skipped, not run late */
                release += period_ns;
                skipped++;
            }
        }
    }
    a.terminate(c);
    a.free_instance(c);
    pa.terminate(pc);
    pa.free_instance(pc);

    /* ---- outputs ----------------------------------------------------------------------------- */
    if (in.samples[0]) {
        f = fopen(in.samples, "wb");
        if (!f || fwrite(wake, sizeof(int64_t), (size_t)done, f) != (size_t)done ||
            fwrite(compute, sizeof(int64_t), (size_t)done, f) != (size_t)done)
            return die("cannot write %s", in.samples);
        fclose(f);
    }
    if (trace) {
        f = fopen(in.trace, "wb");
        if (!f || fwrite(trace, sizeof(double) * (size_t)trace_cols, (size_t)done, f) != (size_t)done)
            return die("cannot write %s", in.trace);
        fclose(f);
    }
    uname(&un);
    cpu_model(cpu, sizeof(cpu));
    f = fopen(in.report, "w");
    if (!f) return die("cannot write %s: %s", in.report, strerror(errno));
    fprintf(f, "{\"status\": \"%s\", \"error\": ", status);
    json_str(f, err);
    fprintf(f, ",\n \"steps\": %ld, \"steps_asked\": %ld, \"missed_deadlines\": %ld, \"skipped_periods\": %ld,\n", done,
            in.steps, missed, skipped);
    fprintf(f, " \"period_s\": %.17g, \"realtime\": %s, \"trace_columns\": %d,\n", in.period,
            in.realtime ? "true" : "false", trace_cols);
    /* strips that touched the wire at one communication step and not at the next */
    fprintf(f, " \"loss_of_contact_events\": %ld,\n", losses);
    fprintf(f, " \"permitted\": {\"mlockall\": %s, \"mlockall_error\": ", p_lock.ok ? "true" : "false");
    json_str(f, p_lock.error);
    fprintf(f, ", \"sched_fifo\": %s, \"sched_fifo_priority\": %d, \"sched_fifo_error\": ", p_fifo.ok ? "true" : "false",
            in.priority);
    json_str(f, p_fifo.error);
    fprintf(f, ", \"cpu_affinity\": %s, \"cpu\": %d, \"cpu_affinity_error\": ", p_cpu.ok ? "true" : "false", in.cpu);
    json_str(f, p_cpu.error);
    fprintf(f, "},\n \"machine\": {\"uname\": ");
    {
        char u[1400];
        snprintf(u, sizeof(u), "%s %s %s %s %s", un.sysname, un.nodename, un.release, un.version, un.machine);
        json_str(f, u);
    }
    fprintf(f, ", \"cpu_model\": ");
    json_str(f, cpu);
    fprintf(f, "}}\n");
    fclose(f);
    fprintf(stderr, "rt_runner: %ld steps, %ld missed deadlines%s%s\n", done, missed, err[0] ? "; " : "", err);
    return strcmp(status, "completed") == 0 ? 0 : 3;
}
