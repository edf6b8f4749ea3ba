/* Random calls into the FMI 2.0 Co-Simulation C ABI of FMUs (make fuzz).
 *
 *   fmi2_fuzz [--calls N] [--seed S] [--timeout SEC] [--hang SEC] [--jobs J] [--in-process]
 *             [--verbose] [--trace] FMU...
 *
 * For each FMU: unzip it to a temporary folder, read modelDescription.xml (GUID, model
 * identifier, value references, types, causality, variability, initial, min/max/start), dlopen
 * binaries/linux64/<modelIdentifier>.so with every symbol bound, and make N calls chosen at
 * random among the 34 fmi2 functions, driven by one seeded random generator (the run is
 * reproducible from --seed). A shadow of the Co-Simulation state machine (phase, time, stop
 * time, saved states) for up to three live instances says which calls the standard forbids:
 * those must be refused (fmi2Error or fmi2Discard), calls that are plainly valid must return
 * fmi2OK, every status must be an fmi2Status, and the logger checks that it is called with the
 * "%s" format and a NUL-terminated UTF-8 message.
 *
 * Each FMU is fuzzed in a child process (--jobs at a time) that reports its progress through
 * shared memory, so that a crash (a signal) or a hang (no finished call for --hang seconds) is
 * reported with the FMU, the seed, the call number and the call in flight. --in-process runs
 * the FMUs one after the other in this process (for valgrind). --verbose adds the statuses and
 * time of each function and keeps the FMUs' own stderr; --trace prints every call.
 *
 * Exit status: 0 when every FMU passed, 1 when a check failed, a child crashed or hung.
 *
 * What is passed is what FMI 2.0 allows an importer to pass, plus what this project's FMUs
 * document that they check: null instances, null arrays with n = 0 or n > 0, null or foreign
 * FMU state pointers (the FMUs compare a state against the set of states they made before they
 * touch it), garbage serialized states. Arrays are always at least n long; instances are never
 * used after fmi2FreeInstance.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <float.h>
#include <ftw.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

/* ---- FMI 2.0 C types (fmi2TypesPlatform.h, fmi2FunctionTypes.h) ---- */
#include "../c_fmu/fmi2_minimal.h"

typedef const char *(*fn_str)(void);
typedef fmi2Status (*fn_c)(fmi2Component);
typedef fmi2Status (*fn_debug)(fmi2Component, fmi2Boolean, size_t, const fmi2String[]);
typedef fmi2Component (*fn_inst)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                 const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef void (*fn_free)(fmi2Component);
typedef fmi2Status (*fn_setup)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                               fmi2Real);
typedef fmi2Status (*fn_getr)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
typedef fmi2Status (*fn_geti)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
typedef fmi2Status (*fn_getb)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
typedef fmi2Status (*fn_gets)(fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]);
typedef fmi2Status (*fn_setr)(fmi2Component, const fmi2ValueReference[], size_t,
                              const fmi2Real[]);
typedef fmi2Status (*fn_seti)(fmi2Component, const fmi2ValueReference[], size_t,
                              const fmi2Integer[]);
typedef fmi2Status (*fn_setb)(fmi2Component, const fmi2ValueReference[], size_t,
                              const fmi2Boolean[]);
typedef fmi2Status (*fn_sets)(fmi2Component, const fmi2ValueReference[], size_t,
                              const fmi2String[]);
typedef fmi2Status (*fn_getstate)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*fn_setstate)(fmi2Component, fmi2FMUstate);
typedef fmi2Status (*fn_sersize)(fmi2Component, fmi2FMUstate, size_t *);
typedef fmi2Status (*fn_ser)(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
typedef fmi2Status (*fn_deser)(fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *);
typedef fmi2Status (*fn_dirder)(fmi2Component, const fmi2ValueReference[], size_t,
                                const fmi2ValueReference[], size_t, const fmi2Real[], fmi2Real[]);
typedef fmi2Status (*fn_setrid)(fmi2Component, const fmi2ValueReference[], size_t,
                                const fmi2Integer[], const fmi2Real[]);
typedef fmi2Status (*fn_getrod)(fmi2Component, const fmi2ValueReference[], size_t,
                                const fmi2Integer[], fmi2Real[]);
typedef fmi2Status (*fn_dostep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef fmi2Status (*fn_status)(fmi2Component, fmi2StatusKind, fmi2Status *);
typedef fmi2Status (*fn_rstatus)(fmi2Component, fmi2StatusKind, fmi2Real *);
typedef fmi2Status (*fn_istatus)(fmi2Component, fmi2StatusKind, fmi2Integer *);
typedef fmi2Status (*fn_bstatus)(fmi2Component, fmi2StatusKind, fmi2Boolean *);
typedef fmi2Status (*fn_sstatus)(fmi2Component, fmi2StatusKind, fmi2String *);

/* The 34 functions, in the order of the standard's fmi2Functions.h. */
#define FUNCTIONS(X)                                                                               \
    X(GetTypesPlatform) X(GetVersion) X(SetDebugLogging) X(Instantiate) X(FreeInstance)            \
    X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate) X(Reset) \
    X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger) X(SetBoolean)    \
    X(SetString) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate) X(SerializedFMUstateSize)          \
    X(SerializeFMUstate) X(DeSerializeFMUstate) X(GetDirectionalDerivative)                       \
    X(SetRealInputDerivatives) X(GetRealOutputDerivatives) X(DoStep) X(CancelStep) X(GetStatus)   \
    X(GetRealStatus) X(GetIntegerStatus) X(GetBooleanStatus) X(GetStringStatus)
#define ENUM_ENTRY(name) F_##name,
enum { FUNCTIONS(ENUM_ENTRY) NFN };
#define NAME_ENTRY(name) "fmi2" #name,
static const char *const FN_NAMES[NFN] = {FUNCTIONS(NAME_ENTRY)};

/* ---- model description ---- */
enum { T_REAL, T_INTEGER, T_BOOLEAN, T_STRING, T_ENUM, NTYPES };
enum { C_PARAMETER, C_CALCULATED_PARAMETER, C_INPUT, C_OUTPUT, C_LOCAL, C_INDEPENDENT };
enum { V_CONSTANT, V_FIXED, V_TUNABLE, V_DISCRETE, V_CONTINUOUS };
enum { I_NONE, I_EXACT, I_APPROX, I_CALCULATED };

typedef struct {
    char *name;
    unsigned vr;
    int type, causality, variability, initial;
    int has_min, has_max, has_start;
    double min, max, start;
} Var;

typedef struct {
    char path[PATH_MAX];  /* the .fmu */
    char label[128];      /* its file name without .fmu */
    char dir[PATH_MAX];   /* where it is unzipped */
    char guid[512];
    char model_identifier[256];
    int can_get_set_state, can_serialize_state;
    Var *vars;
    int nvars;
    char **categories;
    int ncategories;
    /* value reference -> variable index, -1 for none (dense: our value references are indices) */
    int *by_vr;
    unsigned max_vr;
    /* variables of each type (Enumeration counts as Integer for the fmi2 functions) */
    int *of_type[NTYPES];
    int n_of_type[NTYPES];
} Md;

static char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *buf = malloc((size_t)n + 1);
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) {
        free(buf);
        buf = NULL;
    }
    fclose(f);
    if (buf) {
        buf[n] = 0;
        if (len) *len = (size_t)n;
    }
    return buf;
}

/* One XML start tag: its name and attributes (values unescaped). */
#define MAX_ATTR 32
typedef struct {
    char name[64];
    int nattr;
    char *key[MAX_ATTR];
    char *value[MAX_ATTR];
    int closed; /* <.../> */
} Tag;

static void tag_free(Tag *t) {
    for (int i = 0; i < t->nattr; i++) {
        free(t->key[i]);
        free(t->value[i]);
    }
    t->nattr = 0;
}

static char *xml_unescape(const char *s, size_t n) {
    char *out = malloc(n + 1);
    size_t j = 0;
    for (size_t i = 0; i < n; i++) {
        if (s[i] == '&') {
            static const struct { const char *e; char c; } ents[] = {
                {"&lt;", '<'}, {"&gt;", '>'}, {"&amp;", '&'}, {"&quot;", '"'}, {"&apos;", '\''}};
            int done = 0;
            for (size_t k = 0; k < sizeof ents / sizeof ents[0]; k++) {
                size_t el = strlen(ents[k].e);
                if (i + el <= n && strncmp(s + i, ents[k].e, el) == 0) {
                    out[j++] = ents[k].c;
                    i += el - 1;
                    done = 1;
                    break;
                }
            }
            if (!done) out[j++] = s[i];
        } else {
            out[j++] = s[i];
        }
    }
    out[j] = 0;
    return out;
}

/* Parses the start tag at *p (which points at '<'); advances *p past it. 0 on success. */
static int parse_tag(const char **p, Tag *t) {
    const char *s = *p;
    memset(t, 0, sizeof *t);
    if (*s != '<') return -1;
    s++;
    size_t k = 0;
    while (*s && !strchr(" \t\r\n/>", *s)) {
        if (k + 1 < sizeof t->name) t->name[k++] = *s;
        s++;
    }
    t->name[k] = 0;
    for (;;) {
        while (*s == ' ' || *s == '\t' || *s == '\r' || *s == '\n') s++;
        if (*s == '/' && s[1] == '>') {
            t->closed = 1;
            s += 2;
            break;
        }
        if (*s == '>') {
            s++;
            break;
        }
        if (!*s) return -1;
        const char *ks = s;
        while (*s && *s != '=' && *s != ' ' && *s != '>') s++;
        size_t klen = (size_t)(s - ks);
        while (*s == ' ') s++;
        if (*s != '=') return -1;
        s++;
        while (*s == ' ') s++;
        char q = *s;
        if (q != '"' && q != '\'') return -1;
        s++;
        const char *vs = s;
        while (*s && *s != q) s++;
        if (!*s) return -1;
        if (t->nattr < MAX_ATTR) {
            t->key[t->nattr] = strndup(ks, klen);
            t->value[t->nattr] = xml_unescape(vs, (size_t)(s - vs));
            t->nattr++;
        }
        s++;
    }
    *p = s;
    return 0;
}

static const char *attr(const Tag *t, const char *key) {
    for (int i = 0; i < t->nattr; i++)
        if (strcmp(t->key[i], key) == 0) return t->value[i];
    return NULL;
}

/* The next start tag at or after p, skipping comments, processing instructions and end tags. */
static const char *next_start_tag(const char *p) {
    for (;;) {
        p = strchr(p, '<');
        if (!p) return NULL;
        if (strncmp(p, "<!--", 4) == 0) {
            const char *e = strstr(p, "-->");
            if (!e) return NULL;
            p = e + 3;
        } else if (p[1] == '?' || p[1] == '/' || p[1] == '!') {
            p++;
        } else {
            return p;
        }
    }
}

static int lookup(const char *s, const char *const *names, int n, int dflt) {
    if (!s) return dflt;
    for (int i = 0; i < n; i++)
        if (strcmp(s, names[i]) == 0) return i;
    return -2;
}

static int parse_md(Md *md, char *err, size_t errlen) {
    char path[PATH_MAX + 32];
    snprintf(path, sizeof path, "%s/modelDescription.xml", md->dir);
    char *xml = read_file(path, NULL);
    if (!xml) {
        snprintf(err, errlen, "cannot read %s", path);
        return -1;
    }
    static const char *const CAUS[] = {"parameter", "calculatedParameter", "input", "output",
                                       "local", "independent"};
    static const char *const VARI[] = {"constant", "fixed", "tunable", "discrete", "continuous"};
    static const char *const INIT[] = {"none", "exact", "approx", "calculated"};
    static const char *const TYPES[] = {"Real", "Integer", "Boolean", "String", "Enumeration"};
    int cap = 64;
    md->vars = calloc((size_t)cap, sizeof(Var));
    const char *p = xml;
    Tag t;
    int rc = 0;
    while ((p = next_start_tag(p))) {
        if (parse_tag(&p, &t)) {
            snprintf(err, errlen, "malformed XML near offset %ld", (long)(p - xml));
            rc = -1;
            break;
        }
        if (strcmp(t.name, "fmiModelDescription") == 0) {
            const char *g = attr(&t, "guid");
            snprintf(md->guid, sizeof md->guid, "%s", g ? g : "");
        } else if (strcmp(t.name, "CoSimulation") == 0) {
            const char *m = attr(&t, "modelIdentifier");
            snprintf(md->model_identifier, sizeof md->model_identifier, "%s", m ? m : "");
            const char *a = attr(&t, "canGetAndSetFMUstate");
            md->can_get_set_state = a && strcmp(a, "true") == 0;
            a = attr(&t, "canSerializeFMUstate");
            md->can_serialize_state = a && strcmp(a, "true") == 0;
        } else if (strcmp(t.name, "Category") == 0) {
            const char *n = attr(&t, "name");
            if (n) {
                md->categories = realloc(md->categories, sizeof(char *) * (size_t)(md->ncategories + 1));
                md->categories[md->ncategories++] = strdup(n);
            }
        } else if (strcmp(t.name, "ScalarVariable") == 0) {
            if (md->nvars == cap) {
                cap *= 2;
                md->vars = realloc(md->vars, sizeof(Var) * (size_t)cap);
            }
            Var *v = &md->vars[md->nvars];
            memset(v, 0, sizeof *v);
            const char *n = attr(&t, "name"), *vr = attr(&t, "valueReference");
            v->name = strdup(n ? n : "?");
            v->vr = vr ? (unsigned)strtoul(vr, NULL, 10) : 0;
            v->causality = lookup(attr(&t, "causality"), CAUS, 6, C_LOCAL);
            v->variability = lookup(attr(&t, "variability"), VARI, 5, V_CONTINUOUS);
            v->initial = lookup(attr(&t, "initial"), INIT, 4, -1);
            if (v->causality < 0 || v->variability < 0 || v->initial == -2 || !vr) {
                snprintf(err, errlen, "variable %s: unknown causality, variability or initial",
                         v->name);
                rc = -1;
            }
            if (v->initial == -1) { /* FMI 2.0 table of the default initial */
                if (v->causality == C_PARAMETER) v->initial = I_EXACT;
                else if (v->causality == C_CALCULATED_PARAMETER) v->initial = I_CALCULATED;
                else if (v->causality == C_INPUT || v->causality == C_INDEPENDENT) v->initial = I_NONE;
                else v->initial = v->variability == V_CONSTANT ? I_EXACT : I_CALCULATED;
            }
            tag_free(&t);
            const char *q = next_start_tag(p);
            if (!q || parse_tag(&q, &t)) {
                snprintf(err, errlen, "variable %s has no type element", v->name);
                rc = -1;
                break;
            }
            p = q;
            v->type = lookup(t.name, TYPES, 5, -2);
            if (v->type < 0) {
                snprintf(err, errlen, "variable %s: unknown type element <%s>", v->name, t.name);
                rc = -1;
            }
            const char *a;
            if ((a = attr(&t, "min"))) v->has_min = 1, v->min = strtod(a, NULL);
            if ((a = attr(&t, "max"))) v->has_max = 1, v->max = strtod(a, NULL);
            if ((a = attr(&t, "start"))) {
                v->has_start = 1;
                if (v->type == T_BOOLEAN) v->start = strcmp(a, "true") == 0 || strcmp(a, "1") == 0;
                else if (v->type != T_STRING) v->start = strtod(a, NULL);
            }
            if (v->type == T_ENUM) v->has_min = v->has_max = 0; /* the range is the type's */
            md->nvars++;
        }
        tag_free(&t);
        if (rc) break;
    }
    free(xml);
    if (rc) return rc;
    if (!md->guid[0] || !md->model_identifier[0]) {
        snprintf(err, errlen, "no guid or no CoSimulation modelIdentifier");
        return -1;
    }
    md->max_vr = 0;
    for (int i = 0; i < md->nvars; i++)
        if (md->vars[i].vr > md->max_vr) md->max_vr = md->vars[i].vr;
    if (md->max_vr > 10000000) {
        snprintf(err, errlen, "value references up to %u: too sparse for this driver", md->max_vr);
        return -1;
    }
    md->by_vr = malloc(sizeof(int) * (md->max_vr + 1));
    for (unsigned i = 0; i <= md->max_vr; i++) md->by_vr[i] = -1;
    for (int i = 0; i < md->nvars; i++) md->by_vr[md->vars[i].vr] = i;
    for (int ty = 0; ty < NTYPES; ty++) {
        md->of_type[ty] = malloc(sizeof(int) * (size_t)(md->nvars + 1));
        md->n_of_type[ty] = 0;
    }
    for (int i = 0; i < md->nvars; i++) {
        int ty = md->vars[i].type == T_ENUM ? T_INTEGER : md->vars[i].type;
        md->of_type[ty][md->n_of_type[ty]++] = i;
    }
    return 0;
}

static void md_free(Md *md) {
    for (int i = 0; i < md->nvars; i++) free(md->vars[i].name);
    free(md->vars);
    for (int i = 0; i < md->ncategories; i++) free(md->categories[i]);
    free(md->categories);
    free(md->by_vr);
    for (int ty = 0; ty < NTYPES; ty++) free(md->of_type[ty]);
}

/* ---- random numbers: xoshiro256** seeded by splitmix64 ---- */
static uint64_t rng[4];
static uint64_t splitmix(uint64_t *x) {
    uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}
static void rseed(uint64_t seed) {
    for (int i = 0; i < 4; i++) rng[i] = splitmix(&seed);
}
static inline uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
static uint64_t rnext(void) {
    uint64_t r = rotl(rng[1] * 5, 7) * 9, t = rng[1] << 17;
    rng[2] ^= rng[0];
    rng[3] ^= rng[1];
    rng[1] ^= rng[2];
    rng[0] ^= rng[3];
    rng[2] ^= t;
    rng[3] = rotl(rng[3], 45);
    return r;
}
static uint32_t rint_(uint32_t n) { return n ? (uint32_t)(((rnext() >> 32) * (uint64_t)n) >> 32) : 0; }
static double runif(void) { return (double)(rnext() >> 11) * 0x1.0p-53; }
static int chance(double p) { return runif() < p; }
static double rlog(double lo_exp, double hi_exp) { return pow(10.0, lo_exp + (hi_exp - lo_exp) * runif()); }

/* ---- the run's state ---- */
#define NSLOT 3
#define MAXLIVE 12
#define NPOOL 12
#define NDEAD 32
#define ENV_MAGIC 0x46555a5au

enum { P_NONE = -1, P_INSTANTIATED, P_INIT, P_STEP_COMPLETE, P_STEP_FAILED, P_TERMINATED, P_ERROR,
       P_UNKNOWN };
static const char *const PHASE_NAMES[] = {"Instantiated", "InitializationMode", "StepComplete",
                                          "StepFailed", "Terminated", "Error", "unknown"};

/* What the driver knows of an instance (or of a saved state). */
typedef struct {
    int phase;          /* P_UNKNOWN after restoring a state the driver cannot decode */
    int time_known;
    double time;
    double start;
    int stop_known, stop_defined;
    double stop;
} Shadow;

typedef struct {
    fmi2FMUstate ptr;
    Shadow info;
    size_t size; /* its serialized size, 0 while unknown */
} Live;

typedef struct {
    uint32_t magic;
    int slot;
    char name[1100];
} Env;

typedef struct {
    fmi2Component c;
    Shadow s;
    Live live[MAXLIVE];
    int nlive;
    Env env;
    fmi2CallbackFunctions cb;
} Slot;

typedef struct {
    char *bytes;
    size_t len;
    Shadow info;
} Serialized;

typedef struct {
    fn_str GetTypesPlatform, GetVersion;
    fn_debug SetDebugLogging;
    fn_inst Instantiate;
    fn_free FreeInstance;
    fn_setup SetupExperiment;
    fn_c EnterInitializationMode, ExitInitializationMode, Terminate, Reset, CancelStep;
    fn_getr GetReal;
    fn_geti GetInteger;
    fn_getb GetBoolean;
    fn_gets GetString;
    fn_setr SetReal;
    fn_seti SetInteger;
    fn_setb SetBoolean;
    fn_sets SetString;
    fn_getstate GetFMUstate, FreeFMUstate;
    fn_setstate SetFMUstate;
    fn_sersize SerializedFMUstateSize;
    fn_ser SerializeFMUstate;
    fn_deser DeSerializeFMUstate;
    fn_dirder GetDirectionalDerivative;
    fn_setrid SetRealInputDerivatives;
    fn_getrod GetRealOutputDerivatives;
    fn_dostep DoStep;
    fn_status GetStatus;
    fn_rstatus GetRealStatus;
    fn_istatus GetIntegerStatus;
    fn_bstatus GetBooleanStatus;
    fn_sstatus GetStringStatus;
} Api;

/* Progress, in memory shared with the parent: what a crash or a hang is reported with. */
typedef struct {
    volatile uint64_t calls;
    volatile int fn;
    volatile int finished;
    char desc[4000];
} Progress;

#define MAX_REPORTED 12
typedef struct {
    Md md;
    Api api;
    Progress *progress;
    uint64_t seed, calls_wanted;
    int verbose, trace, cur_slot;
    double fn_time[NFN];
    Slot slot[NSLOT];
    Serialized pool[NPOOL];
    int npool;
    fmi2FMUstate dead[NDEAD];
    int ndead, dead_next;
    uint64_t status_count[NFN][7]; /* fmi2OK..fmi2Pending, anything else */
    uint64_t refused_forbidden, refused_unsure, violations, log_calls, panics, nonfinite_reals;
    uint64_t instances_made, steps_ok;
    char violation_text[MAX_REPORTED][1400];
    int nreported;
    char last_log[600];
    char first_nonfinite[300];
    char uri_good[PATH_MAX + 16], uri_plain[PATH_MAX + 16], uri_slash[PATH_MAX + 16],
        uri_pct[PATH_MAX + 16], uri_localhost[PATH_MAX + 32];
} Run;

static Run R;

static void violation(const char *fmt, ...) {
    char what[700];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    R.violations++;
    if (R.nreported < MAX_REPORTED) {
        snprintf(R.violation_text[R.nreported++], sizeof R.violation_text[0],
                 "call #%llu %s: %s\n      call: %s\n      last log: %s",
                 (unsigned long long)R.progress->calls, FN_NAMES[R.progress->fn], what,
                 R.progress->desc, R.last_log[0] ? R.last_log : "(none)");
    }
    if (R.verbose) fprintf(stdout, "VIOLATION %s\n", R.violation_text[R.nreported - 1]);
}

/* Valid UTF-8 and NUL-terminated within `limit` bytes. */
static int utf8_ok(const char *s, size_t limit) {
    const unsigned char *p = (const unsigned char *)s;
    size_t i = 0;
    while (i < limit && p[i]) {
        unsigned c = p[i];
        int n = c < 0x80 ? 0 : (c >> 5) == 6 ? 1 : (c >> 4) == 14 ? 2 : (c >> 3) == 30 ? 3 : -1;
        if (n < 0) return 0;
        if (n == 1 && c < 0xc2) return 0;
        for (int k = 1; k <= n; k++)
            if (i + (size_t)k >= limit || (p[i + k] & 0xc0) != 0x80) return 0;
        i += (size_t)n + 1;
    }
    return i < limit;
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance_name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    R.log_calls++;
    if (!message || strcmp(message, "%s") != 0) {
        /* Anything but "%s" is a bug of the FMU's: the text would be read as a format. */
        violation("logger called with format '%.80s' instead of \"%%s\"",
                  message && utf8_ok(message, 4096) ? message : "(null or not UTF-8)");
        return;
    }
    va_list ap;
    va_start(ap, message);
    const char *text = va_arg(ap, const char *);
    va_end(ap);
    if (!text) {
        violation("logger called with a null message");
        return;
    }
    if (!utf8_ok(text, 1 << 20)) violation("logger message is not NUL-terminated UTF-8");
    if (status < fmi2OK || status > fmi2Pending) violation("logger called with status %d", status);
    if (!instance_name || !utf8_ok(instance_name, 1 << 16))
        violation("logger called with a null or non-UTF-8 instanceName");
    if (!category) {
        violation("logger called with a null category");
    } else {
        int known = 0;
        for (int i = 0; i < R.md.ncategories; i++)
            if (strcmp(category, R.md.categories[i]) == 0) known = 1;
        if (!known) violation("logger called with category '%.60s', not in LogCategories", category);
    }
    const Env *e = env;
    if (!e || e->magic != ENV_MAGIC) {
        violation("logger called with a componentEnvironment that is not the one given");
    } else if (instance_name && strcmp(instance_name, e->name) != 0) {
        violation("logger called with instanceName '%.60s', the instance is '%.60s'",
                  instance_name, e->name);
    }
    snprintf(R.last_log, sizeof R.last_log, "[%s] %s", category ? category : "?", text);
    if (strstr(text, "panic")) {
        R.panics++;
        if (R.panics <= 3) violation("the FMU panicked (caught at the boundary): %.300s", text);
    }
}

#define DESC(...) snprintf(R.progress->desc, sizeof R.progress->desc, __VA_ARGS__)

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double call_started;

static void begin(int fn) {
    R.progress->fn = fn;
    R.progress->desc[0] = 0;
    call_started = now();
}

/* A call returned: count it (and its time), and print it with --trace. */
static void counted(int st) {
    double dt = now() - call_started;
    R.progress->calls++;
    R.fn_time[R.progress->fn] += dt;
    if (R.trace)
        printf("#%llu [slot %d] %s -> %d (%.0f us)\n", (unsigned long long)R.progress->calls,
               R.cur_slot, R.progress->desc, st, dt * 1e6);
}

/* A call returned `st`. `forbidden`: FMI 2.0 forbids the call (or our FMUs document that they
 * refuse it): it must be refused. `valid`: the call is plainly valid and its success does not
 * depend on the model's numerics: it must return fmi2OK. */
static void check(int fn, int st, int forbidden, int valid) {
    counted(st);
    int k = st >= fmi2OK && st <= fmi2Pending ? st : 6;
    R.status_count[fn][k]++;
    if (k == 6) violation("returned %d, which is not an fmi2Status", st);
    else if (st == fmi2Pending) violation("returned fmi2Pending, but the FMU is synchronous");
    else if (st == fmi2Fatal) violation("returned fmi2Fatal");
    if (forbidden) {
        if (st == fmi2OK || st == fmi2Warning)
            violation("accepted a call that must be refused (returned %s)",
                      st == fmi2OK ? "fmi2OK" : "fmi2Warning");
        else
            R.refused_forbidden++;
    } else if (valid && st != fmi2OK) {
        violation("refused a valid call (returned %d)", st);
    } else if (st != fmi2OK) {
        R.refused_unsure++;
    }
}

/* ---- helpers over the shadow ---- */
static int known(const Slot *s) { return s->s.phase != P_UNKNOWN; }
static int in_phase(const Slot *s, int mask) { return known(s) && ((1 << s->s.phase) & mask); }
#define M(p) (1 << (p))

static void after_status(Slot *s, int st) {
    if (st == fmi2Error) s->s.phase = P_ERROR;
}

static void shadow_reset(Shadow *sh) {
    memset(sh, 0, sizeof *sh);
    sh->phase = P_INSTANTIATED;
    sh->time_known = 1;
    sh->stop_known = 1;
}

static const Var *var_of(unsigned vr) {
    return vr <= R.md.max_vr && R.md.by_vr[vr] >= 0 ? &R.md.vars[R.md.by_vr[vr]] : NULL;
}

static int fn_type(int ty) { return ty == T_ENUM ? T_INTEGER : ty; }

/* FMI 2.0's rules for fmi2Set* (section 4.2.4, table of the Co-Simulation functions), with
 * inputs settable before initialization (as importers do and errata of 2.0 allow). */
static int settable(const Var *v, int phase) {
    if (v->variability == V_CONSTANT || v->causality == C_INDEPENDENT) return 0;
    switch (phase) {
    case P_INSTANTIATED:
        return v->causality == C_INPUT || v->initial == I_EXACT || v->initial == I_APPROX;
    case P_INIT:
        return v->causality == C_INPUT || v->initial == I_EXACT;
    case P_STEP_COMPLETE:
        return v->causality == C_INPUT ||
               (v->causality == C_PARAMETER && v->variability == V_TUNABLE);
    default:
        return 0;
    }
}

#define MAXN 512     /* the most value references in one call */
#define MAXCAND 4096 /* the most variables of one type */
static unsigned unknown_vr(void) {
    static const unsigned extra[] = {0x7fffffffu, 0xffffffffu, 0x80000000u, 1000000u};
    switch (rint_(4)) {
    case 0: return R.md.max_vr + 1 + rint_(3);
    case 1: return extra[rint_(4)];
    case 2: return R.md.max_vr + 1 + rint_(1u << 20);
    default: {
        /* a hole below max_vr, if any */
        for (int tries = 0; tries < 4; tries++) {
            unsigned vr = rint_(R.md.max_vr + 1);
            if (!var_of(vr)) return vr;
        }
        return R.md.max_vr + 1;
    }
    }
}

/* Value references for a call on type `ty`: `good` asks for known variables of that type
 * (settable in `phase` when `for_set`), otherwise anything. Returns n. */
static size_t pick_vrs(fmi2ValueReference *vr, size_t cap, int ty, int good, int for_set, int phase) {
    /* the candidates of a good call: the variables of that type (settable in the phase) */
    static int cand[MAXCAND];
    int ncand = 0, nty = R.md.n_of_type[ty];
    for (int k = 0; k < nty && ncand < MAXCAND; k++) {
        int idx = R.md.of_type[ty][k];
        if (!for_set || settable(&R.md.vars[idx], phase)) cand[ncand++] = idx;
    }
    size_t n;
    double r = runif();
    if (r < 0.08 || (good && ncand == 0 && chance(0.9))) n = 0;
    else if (r < 0.55) n = 1;
    else if (r < 0.85) n = 2 + rint_(6);
    else n = (size_t)(good && ncand ? ncand : nty > 0 ? nty : 1) + rint_(3);
    if (n > cap) n = cap;
    for (size_t i = 0; i < n; i++) {
        if (good && ncand > 0) {
            vr[i] = R.md.vars[cand[rint_((uint32_t)ncand)]].vr;
        } else if (good) {
            vr[i] = unknown_vr();
        } else {
            double q = runif();
            if (q < 0.55 && nty > 0) vr[i] = R.md.vars[R.md.of_type[ty][rint_((uint32_t)nty)]].vr;
            else if (q < 0.8 && R.md.nvars > 0) vr[i] = R.md.vars[rint_((uint32_t)R.md.nvars)].vr;
            else vr[i] = unknown_vr();
        }
    }
    return n;
}

static double valid_real(const Var *v) {
    double lo = v->has_min ? v->min : -1e3, hi = v->has_max ? v->max : 1e3;
    if (v->has_min && !v->has_max) hi = fmax(lo, 0.0) + 1e3;
    if (v->has_max && !v->has_min) lo = fmin(hi, 0.0) - 1e3;
    double st = v->has_start ? v->start : 0.5 * (lo + hi);
    double x;
    switch (rint_(12)) {
    case 0: case 1: case 8: case 9: case 10: case 11: x = st; break;
    case 2: x = st * (1.0 + 0.06 * (runif() - 0.5)); break;
    case 3: case 4: x = lo + (hi - lo) * runif(); break;
    case 5: x = v->has_min ? v->min : -rlog(-3, 300); break;
    case 6: x = v->has_max ? v->max : rlog(-3, 300); break;
    default: x = v->has_min && v->has_max ? lo + (hi - lo) * runif() : (runif() - 0.5) * rlog(-300, 300);
    }
    if (v->causality == C_INPUT && chance(0.5)) x = st * (1.0 + 0.06 * (runif() - 0.5)); /* a signal */
    if (v->has_min && x < v->min) x = v->min;
    if (v->has_max && x > v->max) x = v->max;
    if (!isfinite(x)) x = v->has_min ? v->min : 0.0;
    return x;
}

static double wild_real(const Var *v) {
    switch (rint_(14)) {
    case 0: return NAN;
    case 1: return -NAN;
    case 2: return INFINITY;
    case 3: return -INFINITY;
    case 4: return DBL_MAX;
    case 5: return -DBL_MAX;
    case 6: return 5e-324;
    case 7: return -0.0;
    case 8: return v && v->has_min ? nextafter(v->min, -INFINITY) : -1e300;
    case 9: return v && v->has_max ? nextafter(v->max, INFINITY) : 1e300;
    case 10: return (chance(0.5) ? 1 : -1) * rlog(-320, 308);
    case 11: { uint64_t bits = rnext(); double d; memcpy(&d, &bits, 8); return d; }
    case 12: return 0.0;
    default: return v ? valid_real(v) : 1.0;
    }
}

static int real_ok(const Var *v, double x) {
    return isfinite(x) && !(v->has_min && x < v->min) && !(v->has_max && x > v->max);
}

static int valid_int(const Var *v) {
    long lo = v->has_min ? (long)v->min : -100, hi = v->has_max ? (long)v->max : 100;
    if (hi < lo) hi = lo;
    switch (rint_(3)) {
    case 0: if (v->has_start) return (int)v->start; /* fall through */
    case 1: return (int)(lo + (long)rint_((uint32_t)(hi - lo + 1)));
    default: return (int)(chance(0.5) ? lo : hi);
    }
}

static int wild_int(const Var *v) {
    switch (rint_(7)) {
    case 0: return INT_MIN;
    case 1: return INT_MAX;
    case 2: return v && v->has_min ? (int)v->min - 1 : -1;
    case 3: return v && v->has_max ? (int)v->max + 1 : 1 << 30;
    case 4: return (int)rnext();
    case 5: return 0;
    default: return v ? valid_int(v) : 0;
    }
}

static int int_ok(const Var *v, int x) {
    return !(v->has_min && x < v->min) && !(v->has_max && x > v->max);
}

/* ---- the calls ---- */
static const char *status_name(int st) {
    static const char *const n[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    return st >= 0 && st <= 5 ? n[st] : "?";
}

static fmi2Component instantiate_into(Slot *s, int slot_index, int keep) {
    const Api *a = &R.api;
    begin(F_Instantiate);
    /* name */
    static char name[1100];
    int name_ok = 1;
    double r = runif();
    if (r < 0.85) snprintf(name, sizeof name, "fuzz%d_%llu", slot_index, (unsigned long long)R.instances_made);
    else if (r < 0.90) snprintf(name, sizeof name, "\xd0\xb8\xd0\xbd\xd1\x81\xd1\x82 %d \xe2\x9c\x93", slot_index);
    else if (r < 0.93) { memset(name, 'n', 1024); name[1024] = 0; }
    else if (r < 0.965) { name[0] = 0; name_ok = 0; }
    else name_ok = -1; /* null */
    /* fmuType */
    int type = fmi2CoSimulation, type_ok = 1;
    r = runif();
    if (r > 0.95) { type = fmi2ModelExchange; type_ok = 0; }
    else if (r > 0.94) { type = chance(0.5) ? 2 : -1; type_ok = 0; }
    /* GUID */
    static char guid[600];
    const char *gp = guid;
    int guid_ok = 1;
    snprintf(guid, sizeof guid, "%s", R.md.guid);
    r = runif();
    if (r > 0.97) { size_t l = strlen(guid); guid[l > 2 ? l - 2 : 0] ^= 0x01; guid_ok = 0; }
    else if (r > 0.955) { guid[0] = 0; guid_ok = 0; }
    else if (r > 0.94) { gp = NULL; guid_ok = 0; }
    /* resource location */
    const char *uri = R.uri_good;
    int uri_ok = 1; /* 1: good, 0: bad (must be refused), -1: we do not know */
    r = runif();
    if (r < 0.70) uri = R.uri_good;
    else if (r < 0.74) uri = R.uri_plain;
    else if (r < 0.78) uri = R.uri_slash;
    else if (r < 0.82) uri = R.uri_pct;
    else if (r < 0.85) uri = R.uri_localhost;
    else {
        static const char *const bad[] = {"http://example.com/resources", "file://server/share/resources",
                                          "file:relative/resources", "file:///bad%zz", "file:///bad%2",
                                          "file:///bad%ff", "not a uri", "FTP://x/y"};
        static const char *const unsure[] = {"", "file:///nonexistent/fmi2fuzz/resources", "file:///",
                                             "file:///tmp", "FILE:///tmp/x"};
        if (chance(0.5)) { uri = bad[rint_(8)]; uri_ok = 0; }
        else if (chance(0.8)) { uri = unsure[rint_(5)]; uri_ok = -1; }
        else { uri = NULL; uri_ok = -1; }
    }
    /* callbacks */
    Env *env = &s->env;
    const fmi2CallbackFunctions *cbp = &s->cb;
    int cb_ok = 1;
    memset(&s->cb, 0, sizeof s->cb);
    s->cb.logger = logger;
    s->cb.allocateMemory = calloc;
    s->cb.freeMemory = free;
    s->cb.componentEnvironment = env;
    env->magic = ENV_MAGIC;
    env->slot = slot_index;
    /* the name the FMU reports: ours when it is UTF-8, "" otherwise */
    snprintf(env->name, sizeof env->name, "%s", name_ok == -1 ? "" : name);
    r = runif();
    if (r > 0.99) { cbp = NULL; cb_ok = 0; }
    int visible = chance(0.9) ? 0 : (chance(0.5) ? 1 : 7);
    int logging = chance(0.7) ? 0 : (chance(0.8) ? 1 : -3);
    DESC("fmi2Instantiate(name=%s, type=%d, guid=%s, uri=%s, functions=%s, visible=%d, loggingOn=%d)",
         name_ok == -1 ? "NULL" : name_ok == 0 ? "\"\"" : "\"ok\"", type,
         gp ? (guid_ok ? "ok" : "wrong") : "NULL", uri ? uri : "NULL", cbp ? "ok" : "NULL",
         visible, logging);
    fmi2Component c = a->Instantiate(name_ok == -1 ? NULL : name, type, gp, uri, cbp, visible, logging);
    counted(c ? fmi2OK : fmi2Error);
    int must_fail = name_ok <= 0 || !type_ok || !guid_ok || uri_ok == 0;
    int must_work = !must_fail && uri_ok == 1 && cb_ok;
    R.status_count[F_Instantiate][c ? fmi2OK : fmi2Error]++;
    if (must_fail && c) violation("fmi2Instantiate returned an instance for invalid arguments");
    else if (must_work && !c) violation("fmi2Instantiate returned NULL for valid arguments");
    else if (!c) R.refused_unsure += !must_fail, R.refused_forbidden += must_fail;
    if (c) {
        R.instances_made++;
        if (!keep) {
            begin(F_FreeInstance);
            DESC("fmi2FreeInstance(second instance of slot %d)", slot_index);
            a->FreeInstance(c);
            counted(fmi2OK);
            R.status_count[F_FreeInstance][fmi2OK]++;
            return NULL;
        }
        s->c = c;
        shadow_reset(&s->s);
        s->nlive = 0;
    }
    return c;
}

static void forget_states(Slot *s) {
    for (int i = 0; i < s->nlive; i++) {
        R.dead[R.dead_next] = s->live[i].ptr;
        R.dead_next = (R.dead_next + 1) % NDEAD;
        if (R.ndead < NDEAD) R.ndead++;
    }
    s->nlive = 0;
}

static void free_instance(Slot *s, int slot_index) {
    begin(F_FreeInstance);
    DESC("fmi2FreeInstance(slot %d, phase %s, %d live states)", slot_index,
         PHASE_NAMES[s->s.phase], s->nlive);
    R.api.FreeInstance(s->c);
    counted(fmi2OK);
    R.status_count[F_FreeInstance][fmi2OK]++;
    s->c = NULL;
    forget_states(s);
}

static int live_index(const Slot *s, fmi2FMUstate p) {
    for (int i = 0; i < s->nlive; i++)
        if (s->live[i].ptr == p) return i;
    return -1;
}

/* A state pointer for a call on slot `s`: `*own` tells whether it is one of its live ones. */
static fmi2FMUstate pick_state(const Slot *s, int *own, int prefer_own) {
    *own = 0;
    if (s->nlive && (prefer_own || chance(0.6))) {
        *own = 1;
        return s->live[rint_((uint32_t)s->nlive)].ptr;
    }
    double r = runif();
    fmi2FMUstate p = NULL;
    if (r < 0.35) { /* another instance's */
        for (int k = 0; k < NSLOT; k++) {
            const Slot *o = &R.slot[(k + rint_(NSLOT)) % NSLOT];
            if (o != s && o->c && o->nlive) { p = o->live[rint_((uint32_t)o->nlive)].ptr; break; }
        }
    } else if (r < 0.7 && R.ndead) { /* freed */
        p = R.dead[rint_((uint32_t)R.ndead)];
    } else if (r < 0.8) {
        p = NULL;
    } else { /* garbage addresses, never dereferenced by an FMU that checks its states */
        static const uintptr_t g[] = {0x1, 0x10, 0xdeadbeef, (uintptr_t)-1, 0x7fffffff0000};
        p = (fmi2FMUstate)g[rint_(5)];
    }
    if (p && live_index(s, p) >= 0) p = (fmi2FMUstate)0x10; /* a freed address reused: not foreign */
    return p;
}

static void call_setup(Slot *s) {
    int tol_def = chance(0.5), stop_def = chance(0.3);
    double tol = chance(0.9) ? rlog(-10, -2) : wild_real(NULL);
    double start = chance(0.6) ? 0.0 : chance(0.8) ? (runif() - 0.5) * 20 : wild_real(NULL);
    double stop = chance(0.9) ? start + rlog(-2, 1) : wild_real(NULL);
    int args_ok = isfinite(start) && (!stop_def || (isfinite(stop) && stop >= start)) &&
                  (!tol_def || (isfinite(tol) && tol > 0));
    begin(F_SetupExperiment);
    DESC("fmi2SetupExperiment(tolDefined=%d, tol=%g, start=%.17g, stopDefined=%d, stop=%.17g) in %s",
         tol_def, tol, start, stop_def, stop, PHASE_NAMES[s->s.phase]);
    int st = R.api.SetupExperiment(s->c, tol_def, tol, start, stop_def, stop);
    int forbidden = known(s) && s->s.phase != P_INSTANTIATED;
    check(F_SetupExperiment, st, forbidden, !forbidden && known(s) && args_ok);
    if (st == fmi2OK) {
        s->s.phase = P_INSTANTIATED;
        s->s.start = start;
        s->s.time = start;
        s->s.time_known = 1;
        s->s.stop_known = 1;
        s->s.stop_defined = stop_def;
        s->s.stop = stop;
    }
    after_status(s, st);
}

static void call_simple(Slot *s, int fn) {
    int st, forbidden = 0, valid = 0;
    begin(fn);
    DESC("%s in %s", FN_NAMES[fn], PHASE_NAMES[s->s.phase]);
    switch (fn) {
    case F_EnterInitializationMode:
        st = R.api.EnterInitializationMode(s->c);
        forbidden = known(s) && s->s.phase != P_INSTANTIATED;
        valid = !forbidden && known(s);
        check(fn, st, forbidden, valid);
        if (st == fmi2OK) {
            s->s.phase = P_INIT;
            if (s->s.time_known) s->s.time = s->s.start;
        }
        break;
    case F_ExitInitializationMode:
        st = R.api.ExitInitializationMode(s->c);
        forbidden = known(s) && s->s.phase != P_INIT;
        check(fn, st, forbidden, 0); /* initialization may fail for the parameters set */
        if (st == fmi2OK) s->s.phase = P_STEP_COMPLETE;
        break;
    case F_Terminate:
        st = R.api.Terminate(s->c);
        forbidden = known(s) && !in_phase(s, M(P_STEP_COMPLETE) | M(P_STEP_FAILED));
        check(fn, st, forbidden, !forbidden && known(s));
        if (st == fmi2OK) s->s.phase = P_TERMINATED;
        break;
    case F_Reset:
        st = R.api.Reset(s->c);
        check(fn, st, 0, 1);
        if (st == fmi2OK) shadow_reset(&s->s);
        break;
    case F_CancelStep:
        st = R.api.CancelStep(s->c);
        check(fn, st, 1, 0); /* no asynchronous step is ever in progress */
        break;
    default:
        return;
    }
    after_status(s, st);
}

static void call_debug_logging(Slot *s) {
    fmi2String cats[8];
    size_t n = rint_(4);
    int all_known = 1, null_array = 0;
    for (size_t i = 0; i < n; i++) {
        double r = runif();
        if (r < 0.8 && R.md.ncategories) cats[i] = R.md.categories[rint_((uint32_t)R.md.ncategories)];
        else if (r < 0.95) { cats[i] = "noSuchCategory"; all_known = 0; }
        else { cats[i] = NULL; all_known = 0; }
    }
    if (n > 0 && chance(0.05)) null_array = 1;
    if (n == 0 && chance(0.5)) null_array = 1;
    int on = chance(0.5);
    begin(F_SetDebugLogging);
    DESC("fmi2SetDebugLogging(on=%d, n=%zu, categories=%s, all known=%d)", on, n,
         null_array ? "NULL" : "array", all_known);
    int st = R.api.SetDebugLogging(s->c, on, n, null_array ? NULL : cats);
    int has_null = 0;
    for (size_t i = 0; i < n; i++) has_null |= cats[i] == NULL;
    int forbidden = (null_array && n > 0) || (!null_array && has_null);
    check(F_SetDebugLogging, st, forbidden, !forbidden && all_known);
    after_status(s, st);
}


static void call_get(Slot *s, int fn) {
    static fmi2ValueReference vr[MAXN];
    static union { double r[MAXN + 4]; int i[MAXN + 4]; fmi2String s[MAXN + 4]; } out;
    int ty = fn == F_GetReal ? T_REAL : fn == F_GetInteger ? T_INTEGER : fn == F_GetBoolean ? T_BOOLEAN : T_STRING;
    int good = chance(0.85);
    size_t n = pick_vrs(vr, MAXN, ty, good, 0, 0);
    int null_vr = n == 0 ? chance(0.5) : chance(0.01);
    int null_out = n == 0 ? chance(0.5) : chance(0.01);
    int refs_ok = 1;
    for (size_t i = 0; i < n; i++) {
        const Var *v = var_of(vr[i]);
        if (!v || fn_type(v->type) != ty) refs_ok = 0;
    }
    /* guard cells after the n elements must stay untouched */
    const uint64_t GUARD = 0x5a5a5a5a5a5a5a5aULL;
    size_t elsize = ty == T_REAL ? sizeof(double) : ty == T_STRING ? sizeof(fmi2String) : sizeof(int);
    for (size_t i = 0; i < 4; i++) memcpy((char *)&out + n * elsize + i * 8, &GUARD, 8);
    begin(fn);
    DESC("%s(n=%zu, vr[0]=%u, vr=%s, values=%s, known refs=%d) in %s", FN_NAMES[fn], n,
         n ? vr[0] : 0, null_vr ? "NULL" : "array", null_out ? "NULL" : "array", refs_ok,
         PHASE_NAMES[s->s.phase]);
    int st;
    void *vp = null_out ? NULL : (void *)&out;
    const fmi2ValueReference *vrp = null_vr ? NULL : vr;
    switch (fn) {
    case F_GetReal: st = R.api.GetReal(s->c, vrp, n, vp); break;
    case F_GetInteger: st = R.api.GetInteger(s->c, vrp, n, vp); break;
    case F_GetBoolean: st = R.api.GetBoolean(s->c, vrp, n, vp); break;
    default: st = R.api.GetString(s->c, vrp, n, vp); break;
    }
    for (size_t i = 0; i < 4; i++) {
        uint64_t g;
        memcpy(&g, (char *)&out + n * elsize + i * 8, 8);
        if (g != GUARD) {
            violation("wrote past the %zu values it was asked for", n);
            break;
        }
    }
    int forbidden = !refs_ok || (n > 0 && (null_vr || null_out)) ||
                    (known(s) && s->s.phase == P_INSTANTIATED);
    check(fn, st, forbidden, 0);
    if (st == fmi2OK && !null_out) {
        for (size_t i = 0; i < n; i++) {
            if (ty == T_REAL && !isfinite(out.r[i])) {
                if (in_phase(s, M(P_INIT) | M(P_STEP_COMPLETE) | M(P_STEP_FAILED) | M(P_TERMINATED)))
                    violation("fmi2GetReal returned %g for '%s' (outside the error phase)", out.r[i],
                              var_of(vr[i])->name);
                if (!R.nonfinite_reals++ || R.verbose)
                    snprintf(R.first_nonfinite, sizeof R.first_nonfinite, "'%s' = %g at call #%llu (instance time %g)",
                             var_of(vr[i])->name, out.r[i], (unsigned long long)R.progress->calls,
                             s->s.time);
            }
            if (ty == T_BOOLEAN && out.i[i] != 0 && out.i[i] != 1)
                violation("fmi2GetBoolean returned %d for value reference %u", out.i[i], vr[i]);
            if (ty == T_STRING && (!out.s[i] || !utf8_ok(out.s[i], 1 << 20)))
                violation("fmi2GetString returned a null or non-UTF-8 string for %u", vr[i]);
        }
    }
    after_status(s, st);
}

static void call_set(Slot *s, int fn) {
    static fmi2ValueReference vr[MAXN];
    static double rv[MAXN];
    static int iv[MAXN];
    static fmi2String sv[MAXN];
    static char strbuf[8][2100];
    int ty = fn == F_SetReal ? T_REAL : fn == F_SetInteger ? T_INTEGER : fn == F_SetBoolean ? T_BOOLEAN : T_STRING;
    int phase = known(s) ? s->s.phase : P_INSTANTIATED;
    int good = chance(0.8);
    size_t n = pick_vrs(vr, MAXN, ty, good, 1, phase);
    int wild = chance(0.12);
    int values_ok = 1, refs_ok = 1, allowed = 1;
    for (size_t i = 0; i < n; i++) {
        const Var *v = var_of(vr[i]);
        if (!v || fn_type(v->type) != ty) {
            refs_ok = 0;
        } else if (!settable(v, phase)) {
            allowed = 0;
        }
        switch (ty) {
        case T_REAL:
            rv[i] = v && (!wild || chance(0.7)) ? valid_real(v) : wild_real(v);
            if (v && fn_type(v->type) == T_REAL && !real_ok(v, rv[i])) values_ok = 0;
            break;
        case T_INTEGER:
            iv[i] = v && (!wild || chance(0.7)) ? valid_int(v) : wild_int(v);
            if (v && fn_type(v->type) == T_INTEGER && v->type != T_ENUM && !int_ok(v, iv[i])) values_ok = 0;
            if (v && v->type == T_ENUM) values_ok = values_ok && 1; /* not judged */
            break;
        case T_BOOLEAN:
            iv[i] = wild && chance(0.2) ? (chance(0.5) ? 2 : -1) : (int)rint_(2);
            break;
        default: {
            char *b = strbuf[i % 8];
            size_t len = chance(0.9) ? rint_(20) : rint_(2048);
            for (size_t k = 0; k < len; k++) b[k] = (char)(' ' + rint_(95));
            b[len] = 0;
            if (wild && chance(0.3)) b[0] = (char)0xff, b[1] = 0; /* not UTF-8 */
            sv[i] = chance(0.02) ? NULL : b;
            if (!sv[i]) values_ok = 0;
        }
        }
    }
    int null_vr = n == 0 ? chance(0.5) : chance(0.01);
    int null_values = n == 0 ? chance(0.5) : chance(0.01);
    begin(fn);
    DESC("%s(n=%zu, vr[0]=%u, v[0]=%.17g, vr=%s, values=%s, refs ok=%d, settable=%d, values ok=%d) in %s",
         FN_NAMES[fn], n, n ? vr[0] : 0, n ? (ty == T_REAL ? rv[0] : (double)iv[0]) : 0.0,
         null_vr ? "NULL" : "array", null_values ? "NULL" : "array", refs_ok, allowed, values_ok,
         PHASE_NAMES[s->s.phase]);
    if (R.trace) { /* every value, by name */
        size_t l = strlen(R.progress->desc);
        for (size_t i = 0; i < n && l + 80 < sizeof R.progress->desc; i++) {
            const Var *v = var_of(vr[i]);
            l += (size_t)snprintf(R.progress->desc + l, sizeof R.progress->desc - l, " %s=%.17g",
                                  v ? v->name : "?", ty == T_REAL ? rv[i] : (double)iv[i]);
        }
    }
    int st;
    const fmi2ValueReference *vrp = null_vr ? NULL : vr;
    switch (fn) {
    case F_SetReal: st = R.api.SetReal(s->c, vrp, n, null_values ? NULL : rv); break;
    case F_SetInteger: st = R.api.SetInteger(s->c, vrp, n, null_values ? NULL : iv); break;
    case F_SetBoolean: st = R.api.SetBoolean(s->c, vrp, n, null_values ? NULL : iv); break;
    default: st = R.api.SetString(s->c, vrp, n, null_values ? NULL : sv); break;
    }
    int phase_ok = known(s) && in_phase(s, M(P_INSTANTIATED) | M(P_INIT) | M(P_STEP_COMPLETE));
    int forbidden = (known(s) && !phase_ok) || !refs_ok || (refs_ok && known(s) && !allowed) ||
                    !values_ok || (n > 0 && (null_vr || null_values));
    /* strings are checked by the FMU for UTF-8 too; that is not judged here */
    int valid = phase_ok && !forbidden && ty != T_STRING;
    check(fn, st, forbidden, valid);
    after_status(s, st);
}

static void call_do_step(Slot *s) {
    double t = s->s.time, h;
    int t_ok = s->s.time_known; /* 1: t is the FMU's time */
    double r = runif();
    if (!s->s.time_known) t = 0.0;
    if (r < 0.06) { t = wild_real(NULL); t_ok = 0; }
    else if (r < 0.10) { t = s->s.time + (chance(0.5) ? 1 : -1) * rlog(-3, 3) * fmax(1.0, fabs(s->s.time)); t_ok = 0; }
    r = runif();
    int h_ok = 1;
    if (r < 0.55) h = 1e-3;
    else if (r < 0.80) h = rlog(-6, -1);
    else if (r < 0.88) h = rlog(-1, 1);
    else if (r < 0.885) h = rlog(1, 6);
    /* huge steps are valid calls too, but an integrating FMU may take seconds for one */
    else if (r < 0.8853) h = chance(0.8) ? rlog(6, 308) : DBL_MAX;
    else if (r < 0.89) h = chance(0.5) ? 5e-324 : rlog(-320, -6);
    else {
        static const double bad[] = {0.0, -0.0, -1e-3, -1.0, -DBL_MAX, -5e-324, NAN, -NAN,
                                     INFINITY, -INFINITY};
        h = chance(0.8) ? bad[rint_(10)] : -rlog(-300, 300);
        h_ok = 0;
    }
    if (h == 0 || !isfinite(h) || h < 0) h_ok = 0;
    /* keep within a defined stop time most of the time */
    if (t_ok && h_ok && s->s.stop_known && s->s.stop_defined && t + h > s->s.stop && chance(0.9)) {
        h = s->s.stop - t;
        if (!(h > 0)) h = 1e-3;
    }
    /* the FMU may allow for round-off of t_k = t_0 + k h, relative to its time */
    double scale = fmax(fabs(s->s.time), 1.0);
    int clearly_off = !isfinite(t) || fabs(t - s->s.time) > 1e-6 * scale;
    int past_stop = s->s.stop_known && s->s.stop_defined && isfinite(t + h) &&
                    t + h > s->s.stop + 1e-6 * fmax(scale, fabs(h));
    int forbidden = (known(s) && s->s.phase != P_STEP_COMPLETE) || !h_ok || !isfinite(t) ||
                    !isfinite(t + h) || (s->s.time_known && clearly_off) || (t_ok && past_stop);
    int no_prior = chance(0.5);
    begin(F_DoStep);
    DESC("fmi2DoStep(t=%.17g, h=%.17g, noSetFMUStatePriorToCurrentPoint=%d) in %s at time %.17g%s",
         t, h, no_prior, PHASE_NAMES[s->s.phase], s->s.time, s->s.time_known ? "" : " (unknown)");
    int st = R.api.DoStep(s->c, t, h, no_prior);
    check(F_DoStep, st, forbidden, 0);
    if (st == fmi2OK) {
        s->s.phase = P_STEP_COMPLETE;
        s->s.time = t + h;
        s->s.time_known = 1;
        R.steps_ok++;
    } else if (st == fmi2Discard && !forbidden) {
        s->s.phase = P_STEP_FAILED;
    }
    after_status(s, st);
}

static void call_get_state(Slot *s) {
    fmi2FMUstate st_ptr = NULL;
    int own = 0, mode;
    double r = runif();
    if (r < 0.6 && s->nlive < MAXLIVE) { mode = 0; st_ptr = NULL; }           /* new */
    else if (r < 0.85 && s->nlive) { mode = 1; st_ptr = pick_state(s, &own, 1); } /* overwrite */
    else { mode = 2; st_ptr = pick_state(s, &own, 0); if (!st_ptr && s->nlive >= MAXLIVE) st_ptr = (fmi2FMUstate)0x10; }
    int null_arg = chance(0.01);
    begin(F_GetFMUstate);
    DESC("fmi2GetFMUstate(*state=%p (%s), state=%s) in %s", st_ptr,
         own ? "own" : st_ptr ? "foreign/freed/garbage" : "NULL", null_arg ? "NULL" : "&state",
         PHASE_NAMES[s->s.phase]);
    fmi2FMUstate before = st_ptr;
    int st = R.api.GetFMUstate(s->c, null_arg ? NULL : &st_ptr);
    int forbidden = !R.md.can_get_set_state || null_arg || (before && !own);
    int valid = !forbidden && in_phase(s, M(P_INSTANTIATED) | M(P_INIT) | M(P_STEP_COMPLETE) |
                                              M(P_STEP_FAILED) | M(P_TERMINATED));
    check(F_GetFMUstate, st, forbidden, valid);
    if (st == fmi2OK && !null_arg) {
        if (!st_ptr) {
            violation("fmi2GetFMUstate returned fmi2OK and a null state");
        } else if (before == NULL) {
            if (live_index(s, st_ptr) >= 0) violation("fmi2GetFMUstate returned a state that is still live");
            else if (s->nlive < MAXLIVE) {
                s->live[s->nlive].ptr = st_ptr;
                s->live[s->nlive].info = s->s;
                s->live[s->nlive].size = 0;
                s->nlive++;
            }
        } else if (st_ptr != before) {
            violation("fmi2GetFMUstate moved an existing state from %p to %p", before, st_ptr);
        } else {
            int i = live_index(s, st_ptr);
            if (i >= 0) { s->live[i].info = s->s; s->live[i].size = 0; }
        }
    }
    (void)mode;
    after_status(s, st);
}

static void call_set_state(Slot *s) {
    int own;
    fmi2FMUstate p = pick_state(s, &own, chance(0.85));
    begin(F_SetFMUstate);
    DESC("fmi2SetFMUstate(%p, %s) in %s", p, own ? "own" : "foreign/freed/garbage/NULL",
         PHASE_NAMES[s->s.phase]);
    int st = R.api.SetFMUstate(s->c, p);
    int forbidden = !own || !R.md.can_get_set_state;
    /* a state the FMU saved must restore; one decoded from forged bytes may be refused */
    int valid = !forbidden && s->live[live_index(s, p)].info.phase != P_UNKNOWN;
    check(F_SetFMUstate, st, forbidden, valid);
    if (st == fmi2OK && own) s->s = s->live[live_index(s, p)].info;
    after_status(s, st);
}

static void call_free_state(Slot *s) {
    int own;
    fmi2FMUstate p = pick_state(s, &own, chance(0.7));
    int null_arg = chance(0.01);
    begin(F_FreeFMUstate);
    DESC("fmi2FreeFMUstate(&%p (%s), state=%s) in %s", p, own ? "own" : "foreign/freed/garbage/NULL",
         null_arg ? "NULL" : "&state", PHASE_NAMES[s->s.phase]);
    fmi2FMUstate q = p;
    int st = R.api.FreeFMUstate(s->c, null_arg ? NULL : &q);
    int forbidden = (p && !own && !null_arg) || !R.md.can_get_set_state;
    check(F_FreeFMUstate, st, forbidden, own && !null_arg && R.md.can_get_set_state);
    if (st == fmi2OK && own && !null_arg) {
        if (q != NULL) violation("fmi2FreeFMUstate did not set *FMUstate to NULL");
        int i = live_index(s, p);
        R.dead[R.dead_next] = p;
        R.dead_next = (R.dead_next + 1) % NDEAD;
        if (R.ndead < NDEAD) R.ndead++;
        s->live[i] = s->live[--s->nlive];
    }
    after_status(s, st);
}

static void pool_add(const char *bytes, size_t len, const Shadow *info) {
    int i = R.npool < NPOOL ? R.npool++ : (int)rint_(NPOOL);
    if (i < R.npool - 1 || R.npool == NPOOL) free(R.pool[i].bytes);
    R.pool[i].bytes = malloc(len ? len : 1);
    memcpy(R.pool[i].bytes, bytes, len);
    R.pool[i].len = len;
    R.pool[i].info = *info;
}

static uint64_t fnv1a64(const unsigned char *b, size_t n) {
    uint64_t h = 0xcbf29ce484222325ULL;
    for (size_t i = 0; i < n; i++) h = (h ^ b[i]) * 0x00000100000001b3ULL;
    return h;
}

static void call_serialized_size(Slot *s, int *out_live) {
    int own;
    fmi2FMUstate p = pick_state(s, &own, out_live ? 1 : chance(0.75));
    size_t size = 0;
    int null_size = !out_live && chance(0.02);
    begin(F_SerializedFMUstateSize);
    DESC("fmi2SerializedFMUstateSize(%p (%s), size=%s) in %s", p, own ? "own" : "foreign/freed/garbage/NULL",
         null_size ? "NULL" : "&size", PHASE_NAMES[s->s.phase]);
    int st = R.api.SerializedFMUstateSize(s->c, p, null_size ? NULL : &size);
    int forbidden = !own || null_size || !R.md.can_serialize_state;
    check(F_SerializedFMUstateSize, st, forbidden, !forbidden);
    if (st == fmi2OK && own && !null_size) {
        int i = live_index(s, p);
        if (size == 0 || size > (1u << 30)) violation("fmi2SerializedFMUstateSize returned %zu", size);
        else s->live[i].size = size;
        if (out_live) *out_live = i;
    }
    after_status(s, st);
}

static void call_serialize(Slot *s) {
    int own, i = -1;
    fmi2FMUstate p;
    size_t need = 0;
    if (s->nlive && chance(0.85)) {
        i = (int)rint_((uint32_t)s->nlive);
        if (!s->live[i].size) {
            int j = -1;
            /* ask for the size first (a call of its own) */
            call_serialized_size(s, &j);
            if (j < 0 || !s->c) return;
            i = j;
        }
        p = s->live[i].ptr;
        own = 1;
        need = s->live[i].size;
    } else {
        p = pick_state(s, &own, 0);
        if (own) { i = live_index(s, p); need = s->live[i].size; }
        if (own && !need) return;
    }
    size_t size = need ? need : 64;
    double r = runif();
    int too_small = 0, null_bytes = 0;
    if (r < 0.7) size = need ? need : 64;
    else if (r < 0.85) size = (need ? need : 64) + rint_(100);
    else if (r < 0.95 && size > 0) { size = rint_((uint32_t)size); too_small = own; }
    else null_bytes = 1;
    char *buf = null_bytes ? NULL : malloc(size + 16);
    if (buf) memset(buf + size, 0xa5, 16);
    begin(F_SerializeFMUstate);
    DESC("fmi2SerializeFMUstate(%p (%s), bytes=%s, size=%zu, needs %zu) in %s", p,
         own ? "own" : "foreign/freed/garbage/NULL", null_bytes ? "NULL" : "buffer", size, need,
         PHASE_NAMES[s->s.phase]);
    int st = R.api.SerializeFMUstate(s->c, p, buf, size);
    int forbidden = !own || too_small || (null_bytes && need > 0) || !R.md.can_serialize_state;
    check(F_SerializeFMUstate, st, forbidden, !forbidden);
    if (buf) {
        for (int k = 0; k < 16; k++)
            if ((unsigned char)buf[size + k] != 0xa5) {
                violation("fmi2SerializeFMUstate wrote past the %zu bytes of the buffer", size);
                break;
            }
    }
    if (st == fmi2OK && own && buf) pool_add(buf, need, &s->live[i].info);
    free(buf);
    after_status(s, st);
}

static void call_deserialize(Slot *s) {
    static char buf[1 << 16];
    const char *bytes = buf;
    size_t len = 0;
    int must_refuse = 1, must_accept = 0;
    Shadow info;
    memset(&info, 0, sizeof info);
    info.phase = P_UNKNOWN;
    const char *kind;
    double r = runif();
    Serialized *src = R.npool ? &R.pool[rint_((uint32_t)R.npool)] : NULL;
    if (src && src->len > sizeof buf - 64) src = NULL;
    if (src && r < 0.45) {
        kind = "own bytes";
        memcpy(buf, src->bytes, src->len);
        len = src->len;
        must_refuse = 0;
        must_accept = 1;
        info = src->info;
    } else if (src && r < 0.55) {
        kind = "truncated";
        memcpy(buf, src->bytes, src->len);
        len = rint_((uint32_t)src->len);
    } else if (src && r < 0.62) {
        kind = "one bit flipped";
        memcpy(buf, src->bytes, src->len);
        len = src->len;
        buf[rint_((uint32_t)len)] ^= (char)(1u << rint_(8));
    } else if (src && r < 0.66) {
        kind = "one byte appended";
        memcpy(buf, src->bytes, src->len);
        len = src->len + 1;
        buf[len - 1] = (char)rnext();
    } else if (src && src->len >= 36 && r < 0.80) {
        /* payload bytes changed with a valid checksum: may be accepted, must not crash */
        kind = "payload mutated, checksum fixed";
        memcpy(buf, src->bytes, src->len);
        len = src->len;
        int nmut = 1 + (int)rint_(4);
        for (int k = 0; k < nmut; k++) {
            size_t at = 28 + rint_((uint32_t)(len - 36));
            if (chance(0.5)) buf[at] = (char)rnext();
            else buf[at] ^= (char)(1u << rint_(8));
        }
        uint64_t h = fnv1a64((unsigned char *)buf, len - 8);
        memcpy(buf + len - 8, &h, 8);
        must_refuse = 0;
    } else if (src && src->len >= 36 && r < 0.86) {
        /* another FMU's GUID hash, or another format version, with a valid checksum */
        kind = chance(0.5) ? "foreign GUID hash" : "other format version";
        memcpy(buf, src->bytes, src->len);
        len = src->len;
        if (kind[0] == 'f') buf[12 + rint_(8)] ^= 0x10;
        else buf[8] ^= 0x04;
        uint64_t h = fnv1a64((unsigned char *)buf, len - 8);
        memcpy(buf + len - 8, &h, 8);
    } else if (src && src->len >= 36 && r < 0.90) {
        /* a valid frame around random bytes */
        kind = "random payload in a valid frame";
        size_t plen = rint_(400);
        memcpy(buf, src->bytes, 20);
        uint64_t pl = plen;
        memcpy(buf + 20, &pl, 8);
        for (size_t k = 0; k < plen; k++) buf[28 + k] = (char)rnext();
        len = 28 + plen + 8;
        uint64_t h = fnv1a64((unsigned char *)buf, len - 8);
        memcpy(buf + len - 8, &h, 8);
        must_refuse = 0;
    } else if (r < 0.95) {
        kind = "garbage";
        len = rint_(600);
        for (size_t k = 0; k < len; k++) buf[k] = (char)rnext();
    } else if (r < 0.975) {
        kind = "empty";
        len = 0;
        if (chance(0.5)) bytes = NULL;
    } else {
        kind = "NULL bytes, size > 0";
        bytes = NULL;
        len = 1 + rint_(100);
    }
    fmi2FMUstate p = NULL;
    int own = 0;
    double q = runif();
    if (q < 0.2 && s->nlive) p = pick_state(s, &own, 1);
    else if (q < 0.3) p = pick_state(s, &own, 0);
    if (!p && !own && s->nlive >= MAXLIVE) { p = s->live[0].ptr; own = 1; }
    int null_arg = chance(0.01);
    begin(F_DeSerializeFMUstate);
    DESC("fmi2DeSerializeFMUstate(%s, size=%zu, *state=%p (%s), state=%s) in %s", kind, len, p,
         own ? "own" : p ? "foreign" : "NULL", null_arg ? "NULL" : "&state", PHASE_NAMES[s->s.phase]);
    fmi2FMUstate before = p;
    int st = R.api.DeSerializeFMUstate(s->c, bytes, len, null_arg ? NULL : &p);
    int forbidden = must_refuse || (before && !own) || null_arg || !R.md.can_serialize_state;
    check(F_DeSerializeFMUstate, st, forbidden, must_accept && !forbidden);
    if (st == fmi2OK && !null_arg) {
        if (!p) violation("fmi2DeSerializeFMUstate returned fmi2OK and a null state");
        else if (before && p != before) violation("fmi2DeSerializeFMUstate moved an existing state");
        else if (!before) {
            if (live_index(s, p) >= 0) violation("fmi2DeSerializeFMUstate returned a live state");
            else if (s->nlive < MAXLIVE) {
                s->live[s->nlive].ptr = p;
                s->live[s->nlive].info = info;
                s->live[s->nlive].size = 0;
                s->nlive++;
            } else {
                violation("more live states than expected");
            }
        } else {
            int i = live_index(s, p);
            if (i >= 0) { s->live[i].info = info; s->live[i].size = 0; }
        }
    }
    after_status(s, st);
}

static void call_unsupported(Slot *s, int fn) {
    fmi2ValueReference vr[4] = {0, 1, 2, 3};
    fmi2Integer order[4] = {1, 1, 2, 1};
    double v[4] = {1, 2, 3, 4}, out[4];
    size_t n = rint_(5);
    if (R.md.nvars < 4 && n > (size_t)R.md.nvars) n = (size_t)R.md.nvars;
    begin(fn);
    DESC("%s(n=%zu) in %s", FN_NAMES[fn], n, PHASE_NAMES[s->s.phase]);
    int st;
    if (fn == F_GetDirectionalDerivative) st = R.api.GetDirectionalDerivative(s->c, vr, n, vr, n, v, out);
    else if (fn == F_SetRealInputDerivatives) st = R.api.SetRealInputDerivatives(s->c, vr, n, order, v);
    else st = R.api.GetRealOutputDerivatives(s->c, vr, n, order, out);
    check(fn, st, 1, 0); /* the capability flags are false */
    after_status(s, st);
}

static void call_status(Slot *s, int fn) {
    int kind = chance(0.85) ? (int)rint_(4) : (chance(0.5) ? -1 : 17);
    if (fn == F_GetRealStatus && chance(0.6)) kind = fmi2LastSuccessfulTime;
    if (fn == F_GetBooleanStatus && chance(0.6)) kind = fmi2Terminated;
    int null_value = chance(0.03);
    union { fmi2Status st; double r; int i; fmi2String s; } v;
    memset(&v, 0, sizeof v);
    begin(fn);
    DESC("%s(kind=%d, value=%s) in %s", FN_NAMES[fn], kind, null_value ? "NULL" : "&value",
         PHASE_NAMES[s->s.phase]);
    int st;
    int after_step = in_phase(s, M(P_STEP_COMPLETE) | M(P_STEP_FAILED) | M(P_TERMINATED));
    int before_step = in_phase(s, M(P_INSTANTIATED) | M(P_INIT));
    int forbidden = 0, valid = 0;
    switch (fn) {
    case F_GetStatus:
        st = R.api.GetStatus(s->c, kind, null_value ? NULL : &v.st);
        /* fmi2DoStepStatus and fmi2PendingStatus only after a doStep returned fmi2Pending */
        forbidden = before_step || kind != fmi2Terminated;
        break;
    case F_GetRealStatus:
        st = R.api.GetRealStatus(s->c, kind, null_value ? NULL : &v.r);
        forbidden = before_step || kind != fmi2LastSuccessfulTime || null_value;
        valid = !forbidden && after_step;
        if (st == fmi2OK && s->s.time_known && !forbidden && v.r != s->s.time)
            violation("fmi2LastSuccessfulTime is %.17g, the FMU's time is %.17g", v.r, s->s.time);
        if (st == fmi2OK && !s->s.time_known && !null_value) { s->s.time = v.r; s->s.time_known = 1; }
        break;
    case F_GetIntegerStatus:
        st = R.api.GetIntegerStatus(s->c, kind, null_value ? NULL : &v.i);
        forbidden = 1; /* FMI 2.0 defines no integer status */
        break;
    case F_GetBooleanStatus:
        st = R.api.GetBooleanStatus(s->c, kind, null_value ? NULL : &v.i);
        forbidden = before_step || kind != fmi2Terminated || null_value;
        valid = !forbidden && after_step;
        if (st == fmi2OK && !null_value && v.i != 0 && v.i != 1)
            violation("fmi2GetBooleanStatus returned %d", v.i);
        break;
    default:
        st = R.api.GetStringStatus(s->c, kind, null_value ? NULL : &v.s);
        forbidden = before_step || kind != fmi2PendingStatus;
        break;
    }
    check(fn, st, forbidden, valid);
    after_status(s, st);
}

static void call_platform(int fn) {
    begin(fn);
    DESC("%s()", FN_NAMES[fn]);
    const char *v = fn == F_GetTypesPlatform ? R.api.GetTypesPlatform() : R.api.GetVersion();
    counted(fmi2OK);
    R.status_count[fn][fmi2OK]++;
    const char *want = fn == F_GetTypesPlatform ? "default" : "2.0";
    if (!v || strcmp(v, want) != 0) violation("%s returned '%s', not '%s'", FN_NAMES[fn], v ? v : "NULL", want);
}

/* Every function with a null instance: refused (fmi2FreeInstance: nothing happens). */
static void call_null_instance(int fn) {
    int st = fmi2Error;
    fmi2ValueReference vr[1] = {0};
    double d[1] = {0};
    int iv[1] = {0};
    fmi2String sv[1] = {""};
    fmi2FMUstate p = NULL;
    size_t sz;
    begin(fn);
    DESC("%s with a null fmi2Component", FN_NAMES[fn]);
    switch (fn) {
    case F_GetTypesPlatform: case F_GetVersion: call_platform(fn); return;
    case F_Instantiate: return;
    case F_FreeInstance: R.api.FreeInstance(NULL); counted(fmi2OK); R.status_count[fn][0]++; return;
    case F_SetDebugLogging: st = R.api.SetDebugLogging(NULL, 1, 0, NULL); break;
    case F_SetupExperiment: st = R.api.SetupExperiment(NULL, 0, 0, 0, 0, 1); break;
    case F_EnterInitializationMode: st = R.api.EnterInitializationMode(NULL); break;
    case F_ExitInitializationMode: st = R.api.ExitInitializationMode(NULL); break;
    case F_Terminate: st = R.api.Terminate(NULL); break;
    case F_Reset: st = R.api.Reset(NULL); break;
    case F_GetReal: st = R.api.GetReal(NULL, vr, 1, d); break;
    case F_GetInteger: st = R.api.GetInteger(NULL, vr, 1, iv); break;
    case F_GetBoolean: st = R.api.GetBoolean(NULL, vr, 1, iv); break;
    case F_GetString: st = R.api.GetString(NULL, vr, 1, sv); break;
    case F_SetReal: st = R.api.SetReal(NULL, vr, 1, d); break;
    case F_SetInteger: st = R.api.SetInteger(NULL, vr, 1, iv); break;
    case F_SetBoolean: st = R.api.SetBoolean(NULL, vr, 1, iv); break;
    case F_SetString: st = R.api.SetString(NULL, vr, 1, sv); break;
    case F_GetFMUstate: st = R.api.GetFMUstate(NULL, &p); break;
    case F_SetFMUstate: st = R.api.SetFMUstate(NULL, NULL); break;
    case F_FreeFMUstate: st = R.api.FreeFMUstate(NULL, &p); break;
    case F_SerializedFMUstateSize: st = R.api.SerializedFMUstateSize(NULL, NULL, &sz); break;
    case F_SerializeFMUstate: st = R.api.SerializeFMUstate(NULL, NULL, (char *)d, sizeof d); break;
    case F_DeSerializeFMUstate: st = R.api.DeSerializeFMUstate(NULL, (char *)d, sizeof d, &p); break;
    case F_GetDirectionalDerivative: st = R.api.GetDirectionalDerivative(NULL, vr, 1, vr, 1, d, d); break;
    case F_SetRealInputDerivatives: st = R.api.SetRealInputDerivatives(NULL, vr, 1, iv, d); break;
    case F_GetRealOutputDerivatives: st = R.api.GetRealOutputDerivatives(NULL, vr, 1, iv, d); break;
    case F_DoStep: st = R.api.DoStep(NULL, 0, 1e-3, 0); break;
    case F_CancelStep: st = R.api.CancelStep(NULL); break;
    case F_GetStatus: { fmi2Status x; st = R.api.GetStatus(NULL, fmi2DoStepStatus, &x); break; }
    case F_GetRealStatus: st = R.api.GetRealStatus(NULL, fmi2LastSuccessfulTime, d); break;
    case F_GetIntegerStatus: st = R.api.GetIntegerStatus(NULL, fmi2DoStepStatus, iv); break;
    case F_GetBooleanStatus: st = R.api.GetBooleanStatus(NULL, fmi2Terminated, iv); break;
    case F_GetStringStatus: st = R.api.GetStringStatus(NULL, fmi2PendingStatus, sv); break;
    }
    check(fn, st, 1, 0);
    if (p) violation("%s made a state for a null instance", FN_NAMES[fn]);
}

static void call_on(Slot *s, int idx, int fn) {
    switch (fn) {
    case F_GetTypesPlatform: case F_GetVersion: call_platform(fn); break;
    case F_SetDebugLogging: call_debug_logging(s); break;
    case F_Instantiate: { Slot tmp; memset(&tmp, 0, sizeof tmp); instantiate_into(&tmp, idx, 0); break; }
    case F_FreeInstance: free_instance(s, idx); break;
    case F_SetupExperiment: call_setup(s); break;
    case F_EnterInitializationMode: case F_ExitInitializationMode: case F_Terminate: case F_Reset:
    case F_CancelStep: call_simple(s, fn); break;
    case F_GetReal: case F_GetInteger: case F_GetBoolean: case F_GetString: call_get(s, fn); break;
    case F_SetReal: case F_SetInteger: case F_SetBoolean: case F_SetString: call_set(s, fn); break;
    case F_GetFMUstate: call_get_state(s); break;
    case F_SetFMUstate: call_set_state(s); break;
    case F_FreeFMUstate: call_free_state(s); break;
    case F_SerializedFMUstateSize: call_serialized_size(s, NULL); break;
    case F_SerializeFMUstate: call_serialize(s); break;
    case F_DeSerializeFMUstate: call_deserialize(s); break;
    case F_GetDirectionalDerivative: case F_SetRealInputDerivatives: case F_GetRealOutputDerivatives:
        call_unsupported(s, fn); break;
    case F_DoStep: call_do_step(s); break;
    case F_GetStatus: case F_GetRealStatus: case F_GetIntegerStatus: case F_GetBooleanStatus:
    case F_GetStringStatus: call_status(s, fn); break;
    }
}

/* What a sensible importer calls in each phase, with weights; the rest of the time any function. */
typedef struct { int fn; int w; } Weighted;
#define END {-1, 0}
static const Weighted W_INSTANTIATED[] = {{F_SetupExperiment, 12}, {F_EnterInitializationMode, 14},
    {F_SetReal, 30}, {F_SetInteger, 5}, {F_SetBoolean, 5}, {F_GetFMUstate, 6}, {F_SetDebugLogging, 2},
    {F_Reset, 1}, {F_FreeInstance, 1}, END};
static const Weighted W_INIT[] = {{F_SetReal, 25}, {F_SetInteger, 4}, {F_SetBoolean, 4}, {F_GetReal, 20},
    {F_GetInteger, 2}, {F_GetBoolean, 2}, {F_ExitInitializationMode, 25}, {F_GetFMUstate, 3},
    {F_SerializeFMUstate, 2}, {F_Reset, 1}, END};
static const Weighted W_STEP[] = {{F_DoStep, 36}, {F_SetReal, 25}, {F_GetReal, 24}, {F_GetInteger, 2},
    {F_GetBoolean, 3}, {F_SetInteger, 1}, {F_SetBoolean, 1}, {F_GetFMUstate, 6}, {F_SetFMUstate, 3},
    {F_FreeFMUstate, 3}, {F_SerializeFMUstate, 2}, {F_DeSerializeFMUstate, 2}, {F_GetRealStatus, 2},
    {F_GetBooleanStatus, 1}, {F_Terminate, 1}, END};
static const Weighted W_FAILED[] = {{F_SetFMUstate, 40}, {F_Reset, 10}, {F_GetReal, 20}, {F_Terminate, 10},
    {F_GetRealStatus, 5}, {F_GetBooleanStatus, 5}, {F_GetStatus, 3}, {F_FreeInstance, 3}, END};
static const Weighted W_TERMINATED[] = {{F_Reset, 25}, {F_GetReal, 20}, {F_FreeInstance, 10},
    {F_SetFMUstate, 30}, {F_GetFMUstate, 5}, {F_GetRealStatus, 5}, END};
static const Weighted W_ERROR[] = {{F_Reset, 12}, {F_SetFMUstate, 60}, {F_GetReal, 15},
    {F_FreeInstance, 4}, {F_DeSerializeFMUstate, 6}, END};
static const Weighted W_UNKNOWN[] = {{F_Reset, 20}, {F_DoStep, 30}, {F_GetReal, 20}, {F_GetRealStatus, 15},
    {F_SetFMUstate, 10}, END};

static int pick_weighted(const Weighted *w) {
    int total = 0;
    for (const Weighted *p = w; p->fn >= 0; p++) total += p->w;
    int x = (int)rint_((uint32_t)total);
    for (const Weighted *p = w; p->fn >= 0; p++) {
        if (x < p->w) return p->fn;
        x -= p->w;
    }
    return w[0].fn;
}

static int pick_fn(const Slot *s) {
    if (chance(0.10)) return (int)rint_(NFN);
    /* restoring needs a state of this instance: without one, reset */
    if (s->nlive == 0 && in_phase(s, M(P_STEP_FAILED) | M(P_TERMINATED) | M(P_ERROR)) && chance(0.5))
        return F_Reset;
    switch (s->s.phase) {
    case P_INSTANTIATED: return pick_weighted(W_INSTANTIATED);
    case P_INIT: return pick_weighted(W_INIT);
    case P_STEP_COMPLETE: return pick_weighted(W_STEP);
    case P_STEP_FAILED: return pick_weighted(W_FAILED);
    case P_TERMINATED: return pick_weighted(W_TERMINATED);
    case P_ERROR: return pick_weighted(W_ERROR);
    default: return pick_weighted(W_UNKNOWN);
    }
}

/* ---- one FMU ---- */
#define BIND(field, type)                                                                          \
    do {                                                                                           \
        *(void **)&R.api.field = dlsym(lib, "fmi2" #field);                                        \
        if (!R.api.field) {                                                                        \
            snprintf(err, errlen, "symbol fmi2" #field " missing");                                \
            return -1;                                                                             \
        }                                                                                          \
    } while (0)

static int bind_api(void *lib, char *err, size_t errlen) {
    BIND(GetTypesPlatform, fn_str); BIND(GetVersion, fn_str); BIND(SetDebugLogging, fn_debug);
    BIND(Instantiate, fn_inst); BIND(FreeInstance, fn_free); BIND(SetupExperiment, fn_setup);
    BIND(EnterInitializationMode, fn_c); BIND(ExitInitializationMode, fn_c); BIND(Terminate, fn_c);
    BIND(Reset, fn_c); BIND(GetReal, fn_getr); BIND(GetInteger, fn_geti); BIND(GetBoolean, fn_getb);
    BIND(GetString, fn_gets); BIND(SetReal, fn_setr); BIND(SetInteger, fn_seti);
    BIND(SetBoolean, fn_setb); BIND(SetString, fn_sets); BIND(GetFMUstate, fn_getstate);
    BIND(SetFMUstate, fn_setstate); BIND(FreeFMUstate, fn_getstate);
    BIND(SerializedFMUstateSize, fn_sersize); BIND(SerializeFMUstate, fn_ser);
    BIND(DeSerializeFMUstate, fn_deser); BIND(GetDirectionalDerivative, fn_dirder);
    BIND(SetRealInputDerivatives, fn_setrid); BIND(GetRealOutputDerivatives, fn_getrod);
    BIND(DoStep, fn_dostep); BIND(CancelStep, fn_c); BIND(GetStatus, fn_status);
    BIND(GetRealStatus, fn_rstatus); BIND(GetIntegerStatus, fn_istatus);
    BIND(GetBooleanStatus, fn_bstatus); BIND(GetStringStatus, fn_sstatus);
    return 0;
}

/* Fuzzes the unzipped FMU in md->dir; writes the report to fd `out`. Returns 0 when it passed. */
static int fuzz_one(const char *label, const char *dir, Progress *progress, uint64_t seed,
                    uint64_t calls, int verbose, int out) {
    memset(&R, 0, sizeof R);
    R.trace = verbose > 1;
    R.progress = progress;
    R.seed = seed;
    R.calls_wanted = calls;
    R.verbose = verbose;
    snprintf(R.md.dir, sizeof R.md.dir, "%s", dir);
    snprintf(R.md.label, sizeof R.md.label, "%s", label);
    char err[512] = "";
    char report[32768];
    size_t rl = 0;
#define OUT(...) (rl += (size_t)snprintf(report + rl, rl < sizeof report ? sizeof report - rl : 0, __VA_ARGS__))
    if (parse_md(&R.md, err, sizeof err)) {
        OUT("%-20s FAIL: modelDescription.xml: %s\n", label, err);
        if (write(out, report, strlen(report)) < 0) return 1;
        return 1;
    }
    char so[PATH_MAX + 300];
    snprintf(so, sizeof so, "%s/binaries/linux64/%s.so", dir, R.md.model_identifier);
    void *lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!lib || bind_api(lib, err, sizeof err)) {
        OUT("%-20s FAIL: %s\n", label, lib ? err : dlerror());
        if (write(out, report, strlen(report)) < 0) return 1;
        return 1;
    }
    snprintf(R.uri_good, sizeof R.uri_good, "file://%s/resources", dir);
    snprintf(R.uri_plain, sizeof R.uri_plain, "file:%s/resources", dir);
    snprintf(R.uri_slash, sizeof R.uri_slash, "file://%s/resources/", dir);
    snprintf(R.uri_pct, sizeof R.uri_pct, "file://%s/%%72esources", dir);
    snprintf(R.uri_localhost, sizeof R.uri_localhost, "file://localhost%s/resources", dir);
    rseed(seed);
    double t0 = now();
    while (progress->calls < calls) {
        int idx = chance(0.7) ? 0 : 1 + (int)rint_(NSLOT - 1);
        Slot *s = &R.slot[idx];
        R.cur_slot = idx;
        if (!s->c) {
            if (chance(0.9)) instantiate_into(s, idx, 1);
            else call_null_instance((int)rint_(NFN));
            continue;
        }
        call_on(s, idx, pick_fn(s));
    }
    for (int i = 0; i < NSLOT; i++)
        if (R.slot[i].c) free_instance(&R.slot[i], i);
    double wall = now() - t0;
    for (int i = 0; i < R.npool; i++) free(R.pool[i].bytes);
    uint64_t total[7] = {0};
    for (int f = 0; f < NFN; f++)
        for (int k = 0; k < 7; k++) total[k] += R.status_count[f][k];
    int called = 0;
    for (int f = 0; f < NFN; f++) {
        uint64_t n = 0;
        for (int k = 0; k < 7; k++) n += R.status_count[f][k];
        called += n > 0;
    }
    int pass = R.violations == 0 && called == NFN;
    OUT("%-20s %s  seed %llu  calls %llu  wall %.1f s  OK %llu  Warning %llu  Discard %llu  Error %llu"
        "  Fatal %llu  Pending %llu  other %llu\n",
        label, pass ? "pass" : "FAIL", (unsigned long long)seed, (unsigned long long)progress->calls,
        wall, (unsigned long long)total[0], (unsigned long long)total[1], (unsigned long long)total[2],
        (unsigned long long)total[3], (unsigned long long)total[4], (unsigned long long)total[5],
        (unsigned long long)total[6]);
    OUT("%-20s   functions called %d/%d, instances %llu, doSteps OK %llu, refusals of forbidden calls"
        " %llu, other refusals %llu, log messages %llu, non-finite Reals read %llu\n",
        "", called, NFN, (unsigned long long)R.instances_made, (unsigned long long)R.steps_ok,
        (unsigned long long)R.refused_forbidden, (unsigned long long)R.refused_unsure,
        (unsigned long long)R.log_calls, (unsigned long long)R.nonfinite_reals);
    if (verbose) {
        for (int f = 0; f < NFN; f++)
            OUT("%-20s   %-30s OK %-8llu Discard %-8llu Error %-8llu %8.3f s\n", "", FN_NAMES[f],
                (unsigned long long)R.status_count[f][0], (unsigned long long)R.status_count[f][2],
                (unsigned long long)R.status_count[f][3], R.fn_time[f]);
    }
    if (R.nonfinite_reals)
        OUT("%-20s   %s: %s\n", "", verbose ? "last non-finite Real read" : "first non-finite Real read",
            R.first_nonfinite);
    if (R.violations) {
        OUT("%-20s   %llu check(s) failed; the first:\n", "", (unsigned long long)R.violations);
        for (int i = 0; i < R.nreported; i++) OUT("    %s\n", R.violation_text[i]);
    }
    if (called != NFN) OUT("%-20s   not every fmi2 function was called: run more calls\n", "");
    if (rl >= sizeof report) rl = sizeof report - 1;
    if (write(out, report, rl) < 0) return 1;
    md_free(&R.md);
    /* The library stays loaded: unloading a Rust cdylib is not something importers rely on. */
    (void)status_name;
    return pass ? 0 : 1;
}

/* ---- the driver ---- */
static int unzip_to(const char *fmu, const char *dir) {
    pid_t pid = fork();
    if (pid == 0) {
        int devnull = open("/dev/null", O_WRONLY);
        if (devnull >= 0) dup2(devnull, 1);
        execlp("unzip", "unzip", "-qq", "-o", fmu, "-d", dir, (char *)NULL);
        _exit(127);
    }
    int status;
    if (pid < 0 || waitpid(pid, &status, 0) < 0) return -1;
    return WIFEXITED(status) && WEXITSTATUS(status) == 0 ? 0 : -1;
}

static int rm_entry(const char *path, const struct stat *sb, int flag, struct FTW *ftw) {
    (void)sb; (void)flag; (void)ftw;
    return remove(path);
}

typedef struct {
    const char *fmu;
    char label[128];
    char dir[PATH_MAX];
    pid_t pid;
    Progress *progress;
    int pipe_fd;
    double started, last_progress_time;
    uint64_t last_calls;
    int result; /* -1 running, 0 passed, 1 failed */
    char buf[40000];
    size_t len;
} Job;

static void usage(void) {
    fprintf(stderr,
            "usage: fmi2_fuzz [--calls N] [--seed S] [--timeout SEC] [--hang SEC] [--jobs J]"
            " [--in-process] [--verbose] [--trace] FMU...\n");
    exit(2);
}

int main(int argc, char **argv) {
    uint64_t calls = 1000000, seed = 0;
    int have_seed = 0, jobs = 2, in_process = 0, verbose = 0;
    double timeout = 1800, hang = 120;
    int nfmu = 0;
    const char **fmus = calloc((size_t)argc, sizeof(char *));
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--calls") && i + 1 < argc) calls = strtoull(argv[++i], NULL, 10);
        else if (!strcmp(argv[i], "--seed") && i + 1 < argc) seed = strtoull(argv[++i], NULL, 10), have_seed = 1;
        else if (!strcmp(argv[i], "--timeout") && i + 1 < argc) timeout = atof(argv[++i]);
        else if (!strcmp(argv[i], "--hang") && i + 1 < argc) hang = atof(argv[++i]);
        else if (!strcmp(argv[i], "--jobs") && i + 1 < argc) jobs = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--in-process")) in_process = 1;
        else if (!strcmp(argv[i], "--verbose")) verbose = verbose > 1 ? 2 : 1;
        else if (!strcmp(argv[i], "--trace")) verbose = 2;
        else if (argv[i][0] == '-') usage();
        else fmus[nfmu++] = argv[i];
    }
    if (!nfmu) usage();
    if (jobs < 1) jobs = 1;
    if (!have_seed) seed = (uint64_t)time(NULL) % 1000000007ULL;
    setvbuf(stdout, NULL, _IOLBF, 0);
    printf("fmi2_fuzz: %d FMU(s), %llu calls each, seed %llu (reproduce: --seed %llu)\n", nfmu,
           (unsigned long long)calls, (unsigned long long)seed, (unsigned long long)seed);
    Job *job = calloc((size_t)nfmu, sizeof(Job));
    for (int i = 0; i < nfmu; i++) {
        job[i].fmu = fmus[i];
        job[i].result = -1;
        const char *b = strrchr(fmus[i], '/');
        snprintf(job[i].label, sizeof job[i].label, "%s", b ? b + 1 : fmus[i]);
        char *dot = strstr(job[i].label, ".fmu");
        if (dot) *dot = 0;
        snprintf(job[i].dir, sizeof job[i].dir, "/tmp/fmi2fuzz.XXXXXX");
        if (!mkdtemp(job[i].dir) || unzip_to(fmus[i], job[i].dir)) {
            printf("%-20s FAIL: cannot unzip %s (is unzip installed?)\n", job[i].label, fmus[i]);
            job[i].result = 1;
        }
    }
    int failed = 0;
    double t0 = now();
    if (in_process) {
        /* the FMUs' own stderr (refusals of logger-less instances) is noise here; valgrind
         * keeps its own descriptor */
        if (!verbose) {
            int devnull = open("/dev/null", O_WRONLY);
            if (devnull >= 0) dup2(devnull, 2);
            if (devnull > 2) close(devnull);
        }
        for (int i = 0; i < nfmu; i++) {
            if (job[i].result >= 0) { failed |= job[i].result; continue; }
            Progress progress;
            memset(&progress, 0, sizeof progress);
            job[i].result = fuzz_one(job[i].label, job[i].dir, &progress, seed, calls, verbose, 1);
            failed |= job[i].result;
        }
    } else {
        int next = 0, running = 0;
        for (;;) {
            while (running < jobs && next < nfmu) {
                Job *j = &job[next++];
                if (j->result >= 0) { failed |= j->result; continue; }
                j->progress = mmap(NULL, sizeof(Progress), PROT_READ | PROT_WRITE,
                                   MAP_SHARED | MAP_ANONYMOUS, -1, 0);
                memset(j->progress, 0, sizeof(Progress));
                int fd[2];
                if (pipe(fd)) { perror("pipe"); return 1; }
                fflush(stdout);
                pid_t pid = fork();
                if (pid == 0) {
                    close(fd[0]);
                    /* the FMU's own stderr (refusals of logger-less instances) is noise here */
                    if (!verbose) {
                        int devnull = open("/dev/null", O_WRONLY);
                        if (devnull >= 0) dup2(devnull, 2);
                        if (devnull > 2) close(devnull);
                    }
                    int rc = fuzz_one(j->label, j->dir, j->progress, seed, calls, verbose, fd[1]);
                    j->progress->finished = 1;
                    close(fd[1]);
                    _exit(rc);
                }
                close(fd[1]);
                fcntl(fd[0], F_SETFL, O_NONBLOCK);
                j->pid = pid;
                j->pipe_fd = fd[0];
                j->started = j->last_progress_time = now();
                running++;
            }
            if (!running) break;
            usleep(50000);
            for (int i = 0; i < nfmu; i++) {
                Job *j = &job[i];
                if (j->result >= 0 || !j->pid) continue;
                ssize_t r;
                while (j->len + 1 < sizeof j->buf &&
                       (r = read(j->pipe_fd, j->buf + j->len, sizeof j->buf - j->len - 1)) > 0)
                    j->len += (size_t)r;
                int status;
                pid_t w = waitpid(j->pid, &status, WNOHANG);
                double t = now();
                if (j->progress->calls != j->last_calls) {
                    j->last_calls = j->progress->calls;
                    j->last_progress_time = t;
                }
                const char *why = NULL;
                char whybuf[128];
                if (w == 0) {
                    if (t - j->last_progress_time > hang) {
                        snprintf(whybuf, sizeof whybuf, "HANG: no call finished for %.0f s", hang);
                        why = whybuf;
                    } else if (t - j->started > timeout) {
                        snprintf(whybuf, sizeof whybuf, "TIMEOUT: not done after %.0f s", timeout);
                        why = whybuf;
                    }
                    if (!why) continue;
                    kill(j->pid, SIGKILL);
                    waitpid(j->pid, &status, 0);
                }
                while (j->len + 1 < sizeof j->buf &&
                       (r = read(j->pipe_fd, j->buf + j->len, sizeof j->buf - j->len - 1)) > 0)
                    j->len += (size_t)r;
                close(j->pipe_fd);
                j->buf[j->len] = 0;
                running--;
                if (!why && WIFSIGNALED(status)) {
                    snprintf(whybuf, sizeof whybuf, "CRASH: killed by signal %d (%s)", WTERMSIG(status),
                             strsignal(WTERMSIG(status)));
                    why = whybuf;
                } else if (!why && WIFEXITED(status) && WEXITSTATUS(status) != 0 && !j->len) {
                    snprintf(whybuf, sizeof whybuf, "exited with status %d without a report",
                             WEXITSTATUS(status));
                    why = whybuf;
                }
                fputs(j->buf, stdout);
                if (why) {
                    printf("%-20s FAIL: %s in %s at call #%llu, seed %llu\n      call: %s\n"
                           "      reproduce: fmi2_fuzz --seed %llu --calls %llu %s\n",
                           j->label, why, FN_NAMES[j->progress->fn],
                           (unsigned long long)j->progress->calls + 1, (unsigned long long)seed,
                           j->progress->desc, (unsigned long long)seed,
                           (unsigned long long)j->progress->calls + 1, j->fmu);
                    j->result = 1;
                } else {
                    j->result = WIFEXITED(status) && WEXITSTATUS(status) == 0 ? 0 : 1;
                }
                failed |= j->result;
                munmap(j->progress, sizeof(Progress));
                j->pid = 0;
            }
        }
    }
    for (int i = 0; i < nfmu; i++)
        if (job[i].dir[0]) nftw(job[i].dir, rm_entry, 16, FTW_DEPTH | FTW_PHYS);
    printf("fmi2_fuzz: %s, %d FMU(s), seed %llu, %.1f s\n", failed ? "FAILED" : "passed", nfmu,
           (unsigned long long)seed, now() - t0);
    free(job);
    free(fmus);
    return failed ? 1 : 0;
}
