/* A minimal FMI 2.0 co-simulation importer, no Python: loads an unzipped FMU's linux64 binary
 * with dlopen, runs the experiment, prints the outputs as CSV (%.17g) on stdout.
 *
 *   importer UNZIPDIR STOP_TIME COMM_STEP [FIRST_STEP_REPEATS [cpu=N] [fifo=P] [floor=1] [worst=K] [tick=US]]
 *
 * Variables come from modelDescription.xml (the outputs, fmi2_host.h). On stderr it reports
 * the number of malloc/calloc/realloc/fopen calls made while fmi2DoStep ran (real-time check:
 * this executable interposes those functions, counting them when `counting` is set) and the
 * wall time of one fmi2DoStep in microseconds: mean, median, 99th and 99.9th percentile and largest.
 * With FIRST_STEP_REPEATS = R > 0 it then times the first step R times from the state after
 * initialisation (fmi2GetFMUstate / fmi2SetFMUstate) and reports the median: a benchmark
 * builds the FMU so that this step is a shift forward, to time that step without OS noise.
 *
 * It hosts the steps as a real-time loop does: memory locked for the timed loops (mlockall, where
 * permitted) with the stack and every buffer touched before them, the process pinned to one CPU
 * (cpu=N; else the one it starts on), optionally SCHED_FIFO priority P for the timed parts (fifo=P),
 * and no I/O in the loop: the outputs and the step times go to preallocated memory and are written
 * after the run. Per step it records the start, the duration and the minor page faults and context
 * switches (getrusage between steps); it reports the K worst steps (worst=K, default 5) with them,
 * the interrupts, softirqs and steal time of its CPU over the loop, and the stretched steps on the
 * grid of the timer tick (tick=US, the kernel's 1 / HZ; default 4000) through the worst. floor=1
 * then times a step of pure register arithmetic as long as the FMU's median step, as many times, the
 * same way: the machine's own jitter on a step of that length, which no FMU can go below. What the
 * system refuses is reported on stderr and the run goes on without it. (Linux gives SCHED_FIFO tasks
 * 0.95 s of each second by default, kernel.sched_rt_runtime_us: a timed loop longer than that is
 * stopped for the rest of the second.) */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <time.h>

#include "fmi2_host.h"

/* the sanitizers reserve terabytes of shadow memory, which mlockall(MCL_FUTURE) would try to lock */
#if defined(__SANITIZE_ADDRESS__)
#define IMPORTER_NO_LOCK
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define IMPORTER_NO_LOCK
#endif
#endif

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s] %s %d: %s\n", category, name, (int)status, message);
}

static int64_t now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000LL + (int64_t)t.tv_nsec;
}

/* A dependent chain of multiplies and adds on registers: a step that touches no memory. */
static volatile double spin_sink = 1.0;
static void spin(long n) {
    double x = spin_sink;
    long i;
    for (i = 0; i < n; i++) x = x * 0.9999999 + 1e-7;
    spin_sink = x;
}

/* Lock every page mapped now and later (mlockall) once the host and the FMU have allocated what the
 * loop uses: locked, a later allocation beyond RLIMIT_MEMLOCK would fail. 1 when locked. */
static int lock_memory(void) {
#ifndef IMPORTER_NO_LOCK
    return mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
#else
    return 0;
#endif
}

/* Touch a stack region before the loop: with memory locked its pages stay resident, and the
 * FMU's deeper calls take no page fault on the stack. */
static void prefault_stack(void) {
    volatile unsigned char buf[256 * 1024];
    size_t i;
    for (i = 0; i < sizeof(buf); i += 4096) buf[i] = 0;
}

#define MAXROWS 64
/* One CPU's column of a per-CPU counter table (/proc/interrupts, /proc/softirqs): the rows' names and
 * counts; the number of rows, -1 when unreadable. */
typedef struct {
    char name[MAXROWS][24];
    long count[MAXROWS];
    int n;
} table_t;

static void read_table(const char *path, int cpu, table_t *t) {
    char line[4096];
    int col = -1, j = 0;
    char *tok;
    FILE *f = fopen(path, "r");
    t->n = -1;
    if (!f) return;
    if (fgets(line, sizeof(line), f))
        for (tok = strtok(line, " \t\n"); tok; tok = strtok(NULL, " \t\n"), j++)
            if (strncmp(tok, "CPU", 3) == 0 && atoi(tok + 3) == cpu) col = j;
    if (col >= 0) t->n = 0;
    while (col >= 0 && t->n < MAXROWS && fgets(line, sizeof(line), f)) {
        char *p = strchr(line, ':'), *name = line;
        long v = 0;
        if (!p) continue;
        *p = '\0';
        while (*name == ' ') name++;
        tok = strtok(p + 1, " \t\n");
        for (j = 0; tok && j < col; j++) tok = strtok(NULL, " \t\n");
        if (!tok || sscanf(tok, "%ld", &v) != 1) continue;
        {
            size_t len = strlen(name) < sizeof(t->name[0]) - 1 ? strlen(name) : sizeof(t->name[0]) - 1;
            memcpy(t->name[t->n], name, len);
            t->name[t->n][len] = '\0';
        }
        t->count[t->n++] = v;
    }
    fclose(f);
}

/* cpu's steal time in clock ticks (/proc/stat), -1 where unreadable. */
static long read_steal(int cpu) {
    char line[4096], key[32];
    long steal = -1;
    FILE *f = fopen("/proc/stat", "r");
    if (!f) return -1;
    snprintf(key, sizeof(key), "cpu%d ", cpu);
    while (fgets(line, sizeof(line), f)) {
        long u, n, s, id, io, irq, sirq, st;
        if (strncmp(line, key, strlen(key)) == 0 &&
            sscanf(line + strlen(key), "%ld %ld %ld %ld %ld %ld %ld %ld", &u, &n, &s, &id, &io, &irq, &sirq, &st) == 8)
            steal = st;
    }
    fclose(f);
    return steal;
}

/* The counters of a CPU before and after a loop. */
typedef struct {
    table_t irq, soft;
    long steal;
} counters_t;

static void read_counters(int cpu, counters_t *c) {
    read_table("/proc/interrupts", cpu, &c->irq);
    read_table("/proc/softirqs", cpu, &c->soft);
    c->steal = read_steal(cpu);
}

/* Row `name` of b minus that of a (rows matched by name), or -1. */
static long table_diff(const table_t *a, const table_t *b, const char *name) {
    int i, j;
    for (i = 0; i < a->n; i++)
        if (strcmp(a->name[i], name) == 0)
            for (j = 0; j < b->n; j++)
                if (strcmp(b->name[j], name) == 0) return b->count[j] - a->count[i];
    return -1;
}

static long table_sum_diff(const table_t *a, const table_t *b) {
    long sum = 0;
    int i;
    if (a->n < 0 || b->n < 0) return -1;
    for (i = 0; i < a->n; i++) sum += table_diff(a, b, a->name[i]) > 0 ? table_diff(a, b, a->name[i]) : 0;
    return sum;
}

/* The per-step record of a timed loop. */
typedef struct {
    int64_t *start;          /* ns from the loop's first step */
    double *dur;             /* ns */
    long *faults, *switches; /* minor page faults, involuntary context switches since the previous step */
    long n;
    int64_t t0;
    struct rusage ru;
} steps_t;

static int steps_alloc(steps_t *s, long n) {
    s->start = calloc((size_t)n, sizeof(int64_t));
    s->dur = calloc((size_t)n, sizeof(double));
    s->faults = calloc((size_t)n, sizeof(long));
    s->switches = calloc((size_t)n, sizeof(long));
    s->n = 0;
    if (!s->start || !s->dur || !s->faults || !s->switches) return -1;
    memset(s->start, 0, (size_t)n * sizeof(int64_t));
    memset(s->dur, 0, (size_t)n * sizeof(double));
    memset(s->faults, 0, (size_t)n * sizeof(long));
    memset(s->switches, 0, (size_t)n * sizeof(long));
    return 0;
}

static void steps_free(steps_t *s) {
    free(s->start);
    free(s->dur);
    free(s->faults);
    free(s->switches);
}

static void steps_begin(steps_t *s) {
    s->n = 0;
    getrusage(RUSAGE_THREAD, &s->ru);
    s->t0 = now_ns();
}

static void steps_record(steps_t *s, int64_t a, int64_t b) {
    struct rusage r;
    getrusage(RUSAGE_THREAD, &r);
    s->start[s->n] = a - s->t0;
    s->dur[s->n] = (double)(b - a);
    s->faults[s->n] = r.ru_minflt - s->ru.ru_minflt;
    s->switches[s->n] = r.ru_nivcsw - s->ru.ru_nivcsw;
    s->ru = r;
    s->n++;
}

/* Sort a copy of the durations into tmp; mean, median, p99, p99.9, max in us on stderr under label. */
static double steps_report(const steps_t *s, double *tmp, const char *label) {
    long i, n = s->n;
    double sum = 0.0;
    if (n <= 0) return 0.0;
    for (i = 0; i < n; i++) sum += s->dur[i];
    memcpy(tmp, s->dur, (size_t)n * sizeof(double));
    qsort(tmp, (size_t)n, sizeof(double), cmp_double);
    fprintf(stderr, "us per %s: %.4f over %ld steps\n", label, 1e-3 * sum / (double)n, n);
    fprintf(stderr, "median us per %s: %.4f\n", label, 1e-3 * tmp[n / 2]);
    fprintf(stderr, "p99 us per %s: %.4f\n", label, 1e-3 * tmp[(n * 99) / 100]);
    fprintf(stderr, "p99.9 us per %s: %.4f\n", label, 1e-3 * tmp[(n * 999) / 1000]);
    fprintf(stderr, "max us per %s: %.4f\n", label, 1e-3 * tmp[n - 1]);
    return 1e-3 * tmp[n / 2];
}

/* The steps longer than the median + 10 us, and how many of them contain a point of the grid of period
 * tick_ns through the middle of the worst step (within 5 us): a step the local timer interrupt
 * stretched contains a point of that grid, and when the worst step is one of them, about one step per
 * tick of the loop does. */
static void steps_stretched(const steps_t *s, double median_ns, double tick_ns, const char *label) {
    long i, w = 0, n = 0, on = 0;
    double ref;
    for (i = 1; i < s->n; i++)
        if (s->dur[i] > s->dur[w]) w = i;
    ref = (double)s->start[w] + 0.5 * s->dur[w];
    for (i = 0; i < s->n; i++) {
        double a, k;
        if (s->dur[i] <= median_ns + 1e4) continue;
        n++;
        if (tick_ns <= 0.0) continue;
        a = (double)s->start[i] - 5e3 - ref;
        k = (double)(long)(a / tick_ns + (a >= 0 ? 1.0 : 0.0)); /* the first grid point at or after a */
        if (a < 0 && k * tick_ns < a) k += 1.0;
        on += k * tick_ns <= (double)s->start[i] + s->dur[i] + 5e3 - ref;
    }
    fprintf(stderr, "%s: %ld steps longer than the median + 10 us, %ld of them on the %.4f ms grid of the worst\n",
            label, n, on, 1e-6 * tick_ns);
}

/* The k worst steps, largest first, with their start, faults and context switches; then the totals. */
static void steps_worst(const steps_t *s, int k, const char *label) {
    long i, j, nf = 0, ns = 0, fault_steps = 0, switch_steps = 0;
    double prev = 1e300;
    long prev_i = -1;
    for (i = 0; i < s->n; i++) {
        nf += s->faults[i];
        ns += s->switches[i];
        fault_steps += s->faults[i] > 0;
        switch_steps += s->switches[i] > 0;
    }
    fprintf(stderr, "%s: minor page faults %ld (in %ld steps), involuntary context switches %ld (in %ld steps)\n",
            label, nf, fault_steps, ns, switch_steps);
    for (j = 0; j < k && j < s->n; j++) {
        long w = -1;
        for (i = 0; i < s->n; i++)
            if ((s->dur[i] < prev || (s->dur[i] == prev && i > prev_i)) && (w < 0 || s->dur[i] > s->dur[w])) w = i;
        if (w < 0) break;
        fprintf(stderr, "worst %s %ld: step %ld at %.3f ms, %.4f us, faults %ld, switches %ld, the next %.4f us\n",
                label, j + 1, w, 1e-6 * (double)s->start[w], 1e-3 * s->dur[w], s->faults[w], s->switches[w],
                w + 1 < s->n ? 1e-3 * s->dur[w + 1] : 0.0);
        prev = s->dur[w];
        prev_i = w;
    }
}

/* Print the header and rows [0, nrows) of vals (nvars each, row k at time k h). */
static void write_csv(const double *vals, long nrows, double h) {
    long k;
    print_header();
    for (k = 0; k < nrows; k++) print_values(k * h, vals + k * nvars);
    fflush(stdout);
}

int main(int argc, char **argv) {
    char path[4096], guid[128], uri[4200];
    char *md;
    void *lib;
    double stop, h, *vals, tick = 4e6; /* ns: 1 / CONFIG_HZ, 250 on most x86-64 kernels */
    int repeat = 0, i, cpu = -1, fifo = 0, floor_on = 0, worst = 5, rc = 0, locked = 0;
    long n_total, nrows = 0;
    double *tmp;
    steps_t run, rep, flr;
    counters_t c0, c1;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2InstantiateTYPE *inst;
    fmi2FreeInstanceTYPE *freei;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exitm;
    fmi2DoStepTYPE *dostep;
    fmi2GetRealTYPE *getr;
    fmi2GetIntegerTYPE *geti;
    fmi2GetBooleanTYPE *getb;
    fmi2TerminateTYPE *term;
    fmi2ResetTYPE *reset;
    fmi2GetFMUstateTYPE *getst;
    fmi2SetFMUstateTYPE *setst;
    fmi2FreeFMUstateTYPE *freest;
    fmi2Component c;

    if (argc < 4) {
        fprintf(stderr, "usage: %s UNZIPDIR STOP_TIME COMM_STEP [REPEAT [cpu=N] [fifo=P] [floor=1] [worst=K] "
                "[tick=US]]\n", argv[0]);
        return 1;
    }
    stop = atof(argv[2]);
    h = atof(argv[3]);
    if (argc > 4) repeat = atoi(argv[4]);
    for (i = 5; i < argc; i++) {
        double tick_us;
        if (sscanf(argv[i], "tick=%lf", &tick_us) == 1) {
            tick = 1e3 * tick_us;
            continue;
        }
        if (sscanf(argv[i], "cpu=%d", &cpu) == 1 || sscanf(argv[i], "fifo=%d", &fifo) == 1 ||
            sscanf(argv[i], "floor=%d", &floor_on) == 1 || sscanf(argv[i], "worst=%d", &worst) == 1)
            continue;
        fprintf(stderr, "error: option %s: not one of cpu=N, fifo=P, floor=1, worst=K, tick=US\n", argv[i]);
        return 1;
    }

    /* ---- the real-time host: memory locked, one CPU ------------------------------------------- */
    if (cpu < 0) cpu = sched_getcpu();
    {
        cpu_set_t set;
        CPU_ZERO(&set);
        if (cpu >= 0 && cpu < CPU_SETSIZE) CPU_SET(cpu, &set);
        if (cpu >= 0 && cpu < CPU_SETSIZE && sched_setaffinity(0, sizeof(set), &set) == 0)
            fprintf(stderr, "host: pinned to cpu %d\n", cpu);
        else
            fprintf(stderr, "host: pinning to cpu %d refused: %s\n", cpu, strerror(errno));
    }

    snprintf(path, sizeof(path), "%s/modelDescription.xml", argv[1]);
    md = read_file(path);
    if (!md) {
        fprintf(stderr, "cannot read %s\n", path);
        return 1;
    }
    if (attr(md, md + strlen(md), "guid", guid, sizeof(guid))) return 1;
    read_outputs(md);
    lib = open_binary(argv[1], md);
    if (!lib) return 1;
    *(void **)&inst = dlsym(lib, "fmi2Instantiate");
    *(void **)&freei = dlsym(lib, "fmi2FreeInstance");
    *(void **)&setup = dlsym(lib, "fmi2SetupExperiment");
    *(void **)&enter = dlsym(lib, "fmi2EnterInitializationMode");
    *(void **)&exitm = dlsym(lib, "fmi2ExitInitializationMode");
    *(void **)&dostep = dlsym(lib, "fmi2DoStep");
    *(void **)&getr = dlsym(lib, "fmi2GetReal");
    *(void **)&geti = dlsym(lib, "fmi2GetInteger");
    *(void **)&getb = dlsym(lib, "fmi2GetBoolean");
    *(void **)&term = dlsym(lib, "fmi2Terminate");
    *(void **)&reset = dlsym(lib, "fmi2Reset");
    *(void **)&getst = dlsym(lib, "fmi2GetFMUstate");
    *(void **)&setst = dlsym(lib, "fmi2SetFMUstate");
    *(void **)&freest = dlsym(lib, "fmi2FreeFMUstate");
    if (!inst || !freei || !setup || !enter || !exitm || !dostep || !getr || !geti || !getb || !term || !reset ||
        !getst || !setst || !freest) {
        fprintf(stderr, "the binary lacks FMI 2.0 functions\n");
        return 1;
    }
    snprintf(uri, sizeof(uri), "file://%s/resources", argv[1]);
    counting = 1; /* the control: instantiation must allocate (and open the resource) */
    c = inst("importer", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    counting = 0;
    fprintf(stderr, "calls during fmi2Instantiate: %ld\n", n_calls);
    n_calls = 0;
    if (!c) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 2;
    }
    n_total = (long)(stop / h + 0.5);
    vals = calloc((size_t)(n_total + 1) * (size_t)(nvars > 0 ? nvars : 1), sizeof(double));
    tmp = calloc((size_t)(n_total + 1 + repeat), sizeof(double));
    if (!vals || !tmp || steps_alloc(&run, n_total + 1) || steps_alloc(&rep, repeat + 1) ||
        steps_alloc(&flr, floor_on ? n_total + 1 : 1)) {
        fprintf(stderr, "cannot allocate the buffers for %ld steps\n", n_total);
        return 1;
    }
    memset(vals, 0, (size_t)(n_total + 1) * (size_t)(nvars > 0 ? nvars : 1) * sizeof(double));
    memset(tmp, 0, (size_t)(n_total + 1 + repeat) * sizeof(double));
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2True, stop));
    CHECK(enter(c));
    CHECK(exitm(c));
    locked = lock_memory();
#ifndef IMPORTER_NO_LOCK
    if (locked)
        fprintf(stderr, "host: memory locked (mlockall)\n");
    else
        fprintf(stderr, "host: mlockall refused: %s\n", strerror(errno));
#else
    fprintf(stderr, "host: memory not locked (sanitizer build)\n");
#endif
    prefault_stack();
    (void)now_ns(); /* the clock's data page (vDSO) mapped before the loop */
    if (fifo > 0) {
        struct sched_param sp;
        memset(&sp, 0, sizeof(sp));
        sp.sched_priority = fifo;
        if (sched_setscheduler(0, SCHED_FIFO, &sp) == 0)
            fprintf(stderr, "host: SCHED_FIFO priority %d for the timed loops\n", fifo);
        else {
            fprintf(stderr, "host: SCHED_FIFO priority %d refused: %s\n", fifo, strerror(errno));
            fifo = 0;
        }
    }

    /* ---- the timed loop: no I/O, no allocation by the host ----------------------------------- */
    read_counters(cpu, &c0);
    steps_begin(&run);
    {
        long k;
        for (k = 0; k <= n_total; k++) {
            int64_t a, b;
            fmi2Status st;
            if (get_row(c, vals + k * nvars, getr, geti, getb)) {
                rc = 2;
                break;
            }
            nrows = k + 1;
            if (k == n_total) break;
            a = now_ns();
            counting = 1;
            st = dostep(c, k * h, h, fmi2True);
            counting = 0;
            b = now_ns();
            if (st > fmi2Warning) {
                fprintf(stderr, "dostep(c, t, h, fmi2True) failed with status %d\n", st);
                rc = 2;
                break;
            }
            steps_record(&run, a, b);
        }
    }
    read_counters(cpu, &c1);
    if (rc == 0 && floor_on && run.n > 0) {
        /* a register-only step as long as the FMU's median: its iterations from the best of 20 trials */
        int64_t best = INT64_MAX, a, b;
        double med;
        long k, n_iter;
        memcpy(tmp, run.dur, (size_t)run.n * sizeof(double));
        qsort(tmp, (size_t)run.n, sizeof(double), cmp_double);
        med = tmp[run.n / 2];
        for (k = 0; k < 20; k++) {
            a = now_ns();
            spin(10000);
            b = now_ns();
            if (b - a < best) best = b - a;
        }
        n_iter = (long)(10000.0 * med / (double)(best > 0 ? best : 1));
        steps_begin(&flr);
        for (k = 0; k < run.n; k++) {
            a = now_ns();
            spin(n_iter);
            b = now_ns();
            steps_record(&flr, a, b);
        }
    }
    if (locked) munlockall(); /* the host allocates again (stdio, the FMU's state copy) */
    if (rc == 0 && term(c) > fmi2Warning) {
        fprintf(stderr, "term(c) failed\n");
        rc = 2;
    }
    /* the rows recorded, also those before a failed call */
    write_csv(vals, nrows, h);
    if (rc == 0 && repeat > 0) {
        fmi2FMUstate st = NULL;
        CHECK(reset(c));
        CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CHECK(enter(c));
        CHECK(exitm(c));
        CHECK(getst(c, &st));
        if (locked) lock_memory();
        steps_begin(&rep);
        for (i = 0; i < repeat; i++) {
            int64_t a, b;
            CHECK(setst(c, st));
            a = now_ns();
            CHECK(dostep(c, 0.0, h, fmi2True));
            b = now_ns();
            steps_record(&rep, a, b);
        }
        if (locked) munlockall();
        CHECK(freest(c, &st));
        CHECK(term(c));
    }
    if (fifo > 0) {
        struct sched_param sp;
        memset(&sp, 0, sizeof(sp));
        sched_setscheduler(0, SCHED_OTHER, &sp);
    }

    /* ---- after the timed parts: the report ------------------------------------------------------ */
    fprintf(stderr, "calls during fmi2DoStep: %ld\n", n_calls);
    if (run.n > 0) {
        double med = steps_report(&run, tmp, "fmi2DoStep");
        steps_worst(&run, worst, "fmi2DoStep");
        double loop_ns = (double)run.start[run.n - 1] + run.dur[run.n - 1];
        long timer = table_diff(&c0.irq, &c1.irq, "LOC");
        fprintf(stderr, "cpu %d over the loop (%.3f ms): local timer interrupts %ld, all interrupts %ld, steal %ld "
                "clock ticks\n", cpu, 1e-6 * loop_ns, timer, table_sum_diff(&c0.irq, &c1.irq),
                c0.steal >= 0 && c1.steal >= 0 ? c1.steal - c0.steal : -1);
        fprintf(stderr, "softirqs on cpu %d over the loop:", cpu);
        for (i = 0; i < c0.soft.n; i++) fprintf(stderr, " %s %ld", c0.soft.name[i], table_diff(&c0.soft, &c1.soft,
                                                                                                c0.soft.name[i]));
        fprintf(stderr, "\n");
        steps_stretched(&run, 1e3 * med, tick, "fmi2DoStep");
        if (flr.n > 0) {
            fprintf(stderr, "floor: register arithmetic as long as the median step (%.4f us), %ld steps\n", med,
                    flr.n);
            steps_report(&flr, tmp, "floor step");
            steps_worst(&flr, worst, "floor step");
            steps_stretched(&flr, 1e3 * med, tick, "floor step");
        }
    }
    if (rep.n > 0) {
        memcpy(tmp, rep.dur, (size_t)rep.n * sizeof(double));
        qsort(tmp, (size_t)rep.n, sizeof(double), cmp_double);
        fprintf(stderr, "first step median us: %.4f\n", 1e-3 * tmp[rep.n / 2]);
    }
    steps_free(&run);
    steps_free(&rep);
    steps_free(&flr);
    free(vals);
    free(tmp);
    freei(c);
    dlclose(lib);
    free(md);
    return rc;
}
