/* fditk FMU runtime: FMI 3.0 model exchange, FMI 3.0 co-simulation and FMI 2.0
 * co-simulation around one CasADi-generated right-hand side.
 *
 * Built by fditk (fditk.fmu.cgen) together with
 *   fditk_model.c / fditk_model.h   CasADi's C code of  f(x, u, p) -> (ode, y)
 *   fditk_config.h                  sizes, value references and start values
 * and the FMI headers of the standard.  Compile, on any platform:
 *
 *   cc -shared -fPIC -O2 -DFDITK_FMI=3 -DFDITK_CS=0 -I. fditk_fmu.c fditk_model.c -lm
 *
 * (FDITK_FMI=3 FDITK_CS=1: FMI 3.0 co-simulation; FDITK_FMI=2 FDITK_CS=1: FMI 2.0
 * co-simulation).  Nothing but libc and libm is needed at run time.
 *
 * The variables are one array v[] of Float64 indexed by value reference:
 *   v[0] time, then the states x, their derivatives, the inputs u, the parameters p,
 *   the outputs that are not states, and the RK4 step [s] (co-simulation).
 * Co-simulation integrates the states with classic RK4, inputs held over the
 * communication step (zero-order hold), in n = ceil(H / rk4_step) equal substeps.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fditk_config.h"
#include "fditk_model.h"

#if FDITK_FMI == 2
#include "fmi2Functions.h"
#else
#include "fmi3Functions.h"
#endif

typedef struct {
    double v[FDITK_NV];
    double k1[FDITK_NX + 1], k2[FDITK_NX + 1], k3[FDITK_NX + 1], k4[FDITK_NX + 1];
    double xt[FDITK_NX + 1];
    double ybuf[FDITK_NYF + 1];
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
    int dirty;              /* outputs / derivatives must be evaluated again */
    int initialized;
} Inst;

static Inst *inst_new(void) {
    casadi_int n_arg, n_res, n_iw, n_w;
    Inst *c = (Inst *)calloc(1, sizeof(Inst));
    if (!c) return NULL;
    FDITK_F_WORK(&n_arg, &n_res, &n_iw, &n_w);
    c->arg = (const casadi_real **)calloc((size_t)n_arg + 1, sizeof(casadi_real *));
    c->res = (casadi_real **)calloc((size_t)n_res + 1, sizeof(casadi_real *));
    c->iw = (casadi_int *)calloc((size_t)n_iw + 1, sizeof(casadi_int));
    c->w = (casadi_real *)calloc((size_t)n_w + 1, sizeof(casadi_real));
    if (!c->arg || !c->res || !c->iw || !c->w) {
        free(c->arg); free(c->res); free(c->iw); free(c->w); free(c);
        return NULL;
    }
    memcpy(c->v, fditk_start, sizeof(c->v));
    c->dirty = 1;
    return c;
}

static void inst_free(Inst *c) {
    if (!c) return;
    free(c->arg); free(c->res); free(c->iw); free(c->w); free(c);
}

/* dx = f(x, u, p); with outputs, also the outputs (stored in v[]). */
static void eval(Inst *c, const double *x, double *dx, int outputs) {
    int k;
    c->arg[0] = x;
    c->arg[1] = c->v + FDITK_VR_U;
    c->arg[2] = c->v + FDITK_VR_P;
    c->res[0] = dx;
    c->res[1] = outputs ? c->ybuf : NULL;
    FDITK_F(c->arg, c->res, c->iw, c->w, 0);
    if (outputs)
        for (k = 0; k < FDITK_NYF; k++)
            if (fditk_y_vr[k] >= FDITK_VR_Y) c->v[fditk_y_vr[k]] = c->ybuf[k];
}

static void refresh(Inst *c) {
    if (!c->dirty) return;
    eval(c, c->v + FDITK_VR_X, c->v + FDITK_VR_DX, 1);
    c->dirty = 0;
}

/* Classic RK4 over h, inputs held. */
static void rk4(Inst *c, double h) {
    int i;
    double *x = c->v + FDITK_VR_X;
    eval(c, x, c->k1, 0);
    for (i = 0; i < FDITK_NX; i++) c->xt[i] = x[i] + 0.5 * h * c->k1[i];
    eval(c, c->xt, c->k2, 0);
    for (i = 0; i < FDITK_NX; i++) c->xt[i] = x[i] + 0.5 * h * c->k2[i];
    eval(c, c->xt, c->k3, 0);
    for (i = 0; i < FDITK_NX; i++) c->xt[i] = x[i] + h * c->k3[i];
    eval(c, c->xt, c->k4, 0);
    for (i = 0; i < FDITK_NX; i++)
        x[i] += h / 6.0 * (c->k1[i] + 2.0 * c->k2[i] + 2.0 * c->k3[i] + c->k4[i]);
}

/* Advance by H in ceil(H / rk4_step) equal RK4 substeps; 0 if the states stay finite. */
static int advance(Inst *c, double H) {
    double hs = c->v[FDITK_VR_STEP];
    long n, k;
    int i;
    if (!(H > 0.0)) return H == 0.0 ? 0 : 1;
    if (!(hs > 0.0) || !isfinite(hs)) return 2;
    n = (long)ceil(H / hs - 1e-9);
    if (n < 1) n = 1;
    for (k = 0; k < n; k++) rk4(c, H / (double)n);
    c->v[0] += H;
    c->dirty = 1;
    for (i = 0; i < FDITK_NX; i++)
        if (!isfinite(c->v[FDITK_VR_X + i])) return 3;
    return 0;
}

static int vr_ok(unsigned long vr) { return vr < FDITK_NV; }

static int settable(unsigned long vr) {
    /* states (start values and continuous states), inputs, parameters, the RK4 step */
    return vr == 0 || (vr >= FDITK_VR_X && vr < FDITK_VR_X + FDITK_NX) ||
           (vr >= FDITK_VR_U && vr < FDITK_VR_Y) || vr == FDITK_VR_STEP;
}

static int in_range(unsigned long vr, double value) {
    /* the variable's declared [min, max] (a NaN is in no range) */
    return value >= fditk_min[vr] && value <= fditk_max[vr];
}

/* ------------------------------------------------------------------ FMI 2.0 CS */
#if FDITK_FMI == 2

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)name; (void)resources; (void)cb; (void)visible; (void)logging;
    if (type != fmi2CoSimulation) return NULL;
    if (guid && strcmp(guid, FDITK_GUID) != 0) return NULL;
    return (fmi2Component)inst_new();
}

void fmi2FreeInstance(fmi2Component c) { inst_free((Inst *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Inst *)c)->v[0] = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Inst *s = (Inst *)c;
    s->initialized = 1;
    s->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    Inst *s = (Inst *)c;
    memcpy(s->v, fditk_start, sizeof(s->v));
    s->dirty = 1;
    s->initialized = 0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    Inst *s = (Inst *)c;
    size_t i;
    refresh(s);
    for (i = 0; i < n; i++) {
        if (!vr_ok(vr[i])) return fmi2Error;
        value[i] = s->v[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    Inst *s = (Inst *)c;
    size_t i;
    for (i = 0; i < n; i++) {
        if (!vr_ok(vr[i]) || !settable(vr[i]) || !in_range(vr[i], value[i]))
            return fmi2Error;
    }
    for (i = 0; i < n; i++) {
        s->v[vr[i]] = value[i];
    }
    s->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st) {
    (void)c; (void)st;
    return fmi2Error;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) {
    (void)c; (void)st;
    return fmi2Error;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st) {
    (void)c; (void)st;
    return fmi2Error;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *n) {
    (void)c; (void)st; (void)n;
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n) {
    (void)c; (void)st; (void)b; (void)n;
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *st) {
    (void)c; (void)b; (void)n; (void)st;
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz;
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t n, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)c; (void)vr; (void)order; (void)value;
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)c; (void)vr; (void)order; (void)value;
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real H, fmi2Boolean noSetPrior) {
    Inst *s = (Inst *)c;
    (void)noSetPrior;
    s->v[0] = t;
    return advance(s, H) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)c; (void)k; *v = fmi2OK;
    return fmi2OK;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    Inst *s = (Inst *)c;
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = s->v[0];
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)c;
    if (k != fmi2Terminated) return fmi2Discard;
    *v = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}

/* ------------------------------------------------------------- FMI 3.0 ME / CS */
#else

#define UNSUPPORTED_GET(T, N)                                                          \
    fmi3Status fmi3Get##N(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,    \
                          T values[], size_t nv) {                                      \
        (void)c; (void)vr; (void)values; (void)nv;                                      \
        return nvr ? fmi3Error : fmi3OK;                                                \
    }
#define UNSUPPORTED_SET(T, N)                                                          \
    fmi3Status fmi3Set##N(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,    \
                          const T values[], size_t nv) {                                \
        (void)c; (void)vr; (void)values; (void)nv;                                      \
        return nvr ? fmi3Error : fmi3OK;                                                \
    }

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n,
                               const fmi3String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi3OK;
}

static fmi3Instance instantiate(fmi3String token) {
    if (token && strcmp(token, FDITK_GUID) != 0) return NULL;
    return (fmi3Instance)inst_new();
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token,
                                          fmi3String resources, fmi3Boolean visible,
                                          fmi3Boolean logging, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback log) {
    (void)name; (void)resources; (void)visible; (void)logging; (void)env; (void)log;
#if FDITK_CS
    (void)token;
    return NULL;
#else
    return instantiate(token);
#endif
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean logging, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference required[], size_t nRequired, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update) {
    (void)name; (void)resources; (void)visible; (void)logging; (void)eventModeUsed;
    (void)earlyReturnAllowed; (void)required; (void)nRequired; (void)env; (void)log;
    (void)update;
#if FDITK_CS
    return instantiate(token);
#else
    (void)token;
    return NULL;
#endif
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean logging, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
    fmi3ClockUpdateCallback clock, fmi3LockPreemptionCallback lock,
    fmi3UnlockPreemptionCallback unlock) {
    (void)name; (void)token; (void)resources; (void)visible; (void)logging; (void)env;
    (void)log; (void)clock; (void)lock; (void)unlock;
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) { inst_free((Inst *)c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean stopDefined,
                                       fmi3Float64 stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Inst *)c)->v[0] = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Inst *s = (Inst *)c;
    s->initialized = 1;
    s->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }

fmi3Status fmi3Reset(fmi3Instance c) {
    Inst *s = (Inst *)c;
    memcpy(s->v, fditk_start, sizeof(s->v));
    s->dirty = 1;
    s->initialized = 0;
    return fmi3OK;
}

UNSUPPORTED_GET(fmi3Float32, Float32)
UNSUPPORTED_GET(fmi3Int8, Int8)
UNSUPPORTED_GET(fmi3UInt8, UInt8)
UNSUPPORTED_GET(fmi3Int16, Int16)
UNSUPPORTED_GET(fmi3UInt16, UInt16)
UNSUPPORTED_GET(fmi3Int32, Int32)
UNSUPPORTED_GET(fmi3UInt32, UInt32)
UNSUPPORTED_GET(fmi3Int64, Int64)
UNSUPPORTED_GET(fmi3UInt64, UInt64)
UNSUPPORTED_GET(fmi3Boolean, Boolean)
UNSUPPORTED_GET(fmi3String, String)
UNSUPPORTED_SET(fmi3Float32, Float32)
UNSUPPORTED_SET(fmi3Int8, Int8)
UNSUPPORTED_SET(fmi3UInt8, UInt8)
UNSUPPORTED_SET(fmi3Int16, Int16)
UNSUPPORTED_SET(fmi3UInt16, UInt16)
UNSUPPORTED_SET(fmi3Int32, Int32)
UNSUPPORTED_SET(fmi3UInt32, UInt32)
UNSUPPORTED_SET(fmi3Int64, Int64)
UNSUPPORTED_SET(fmi3UInt64, UInt64)
UNSUPPORTED_SET(fmi3Boolean, Boolean)
UNSUPPORTED_SET(fmi3String, String)

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nv) {
    Inst *s = (Inst *)c;
    size_t i;
    if (nv < nvr) return fmi3Error;
    refresh(s);
    for (i = 0; i < nvr; i++) {
        if (!vr_ok(vr[i])) return fmi3Error;
        values[i] = s->v[vr[i]];
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nv) {
    Inst *s = (Inst *)c;
    size_t i;
    if (nv < nvr) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (!vr_ok(vr[i]) || !settable(vr[i]) || !in_range(vr[i], values[i]))
            return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        s->v[vr[i]] = values[i];
    }
    s->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t sizes[], fmi3Binary values[], size_t nv) {
    (void)c; (void)vr; (void)sizes; (void)values; (void)nv;
    return nvr ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t sizes[], const fmi3Binary values[], size_t nv) {
    (void)c; (void)vr; (void)sizes; (void)values; (void)nv;
    return nvr ? fmi3Error : fmi3OK;
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    (void)c; (void)vr; (void)values;
    return nvr ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    (void)c; (void)vr; (void)values;
    return nvr ? fmi3Error : fmi3OK;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr,
                                               size_t *n) {
    (void)c; (void)vr; (void)n;
    return fmi3Error;
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dep,
                                       size_t elem[], fmi3ValueReference indep[],
                                       size_t elemIndep[], fmi3DependencyKind kinds[],
                                       size_t n) {
    (void)c; (void)dep; (void)elem; (void)indep; (void)elemIndep; (void)kinds; (void)n;
    return fmi3Error;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *st) {
    (void)c; (void)st;
    return fmi3Error;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState st) {
    (void)c; (void)st;
    return fmi3Error;
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *st) {
    (void)c; (void)st;
    return fmi3Error;
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState st, size_t *n) {
    (void)c; (void)st; (void)n;
    return fmi3Error;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState st, fmi3Byte b[], size_t n) {
    (void)c; (void)st; (void)b; (void)n;
    return fmi3Error;
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte b[], size_t n,
                                   fmi3FMUState *st) {
    (void)c; (void)b; (void)n; (void)st;
    return fmi3Error;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[],
                                        size_t nu, const fmi3ValueReference k[], size_t nk,
                                        const fmi3Float64 seed[], size_t ns,
                                        fmi3Float64 sens[], size_t nsens) {
    (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens;
    (void)nsens;
    return fmi3Error;
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[],
                                    size_t nu, const fmi3ValueReference k[], size_t nk,
                                    const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 sens[], size_t nsens) {
    (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens;
    (void)nsens;
    return fmi3Error;
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { (void)c; return fmi3Error; }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { (void)c; return fmi3Error; }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                  fmi3Float64 iv[], fmi3IntervalQualifier q[]) {
    (void)c; (void)vr; (void)iv; (void)q;
    return n ? fmi3Error : fmi3OK;
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                   fmi3UInt64 cnt[], fmi3UInt64 res[],
                                   fmi3IntervalQualifier q[]) {
    (void)c; (void)vr; (void)cnt; (void)res; (void)q;
    return n ? fmi3Error : fmi3OK;
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                               fmi3Float64 s[]) {
    (void)c; (void)vr; (void)s;
    return n ? fmi3Error : fmi3OK;
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                fmi3UInt64 cnt[], fmi3UInt64 res[]) {
    (void)c; (void)vr; (void)cnt; (void)res;
    return n ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                  const fmi3Float64 iv[]) {
    (void)c; (void)vr; (void)iv;
    return n ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 cnt[], const fmi3UInt64 res[]) {
    (void)c; (void)vr; (void)cnt; (void)res;
    return n ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                               const fmi3Float64 s[]) {
    (void)c; (void)vr; (void)s;
    return n ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                const fmi3UInt64 cnt[], const fmi3UInt64 res[]) {
    (void)c; (void)vr; (void)cnt; (void)res;
    return n ? fmi3Error : fmi3OK;
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { (void)c; return fmi3OK; }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *needUpdate,
                                    fmi3Boolean *terminate, fmi3Boolean *nominalsChanged,
                                    fmi3Boolean *valuesChanged, fmi3Boolean *nextTimeDefined,
                                    fmi3Float64 *nextTime) {
    (void)c;
    if (needUpdate) *needUpdate = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (nominalsChanged) *nominalsChanged = fmi3False;
    if (valuesChanged) *valuesChanged = fmi3False;
    if (nextTimeDefined) *nextTimeDefined = fmi3False;
    if (nextTime) *nextTime = 0.0;
    return fmi3OK;
}

/* model exchange */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { (void)c; return fmi3OK; }

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetPrior,
                                       fmi3Boolean *enterEvent, fmi3Boolean *terminate) {
    (void)c; (void)noSetPrior;
    if (enterEvent) *enterEvent = fmi3False;
    if (terminate) *terminate = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) {
    ((Inst *)c)->v[0] = t;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    Inst *s = (Inst *)c;
    if (nx != FDITK_NX) return fmi3Error;
    memcpy(s->v + FDITK_VR_X, x, sizeof(double) * FDITK_NX);
    s->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx) {
    Inst *s = (Inst *)c;
    if (nx != FDITK_NX) return fmi3Error;
    refresh(s);
    memcpy(dx, s->v + FDITK_VR_DX, sizeof(double) * FDITK_NX);
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz) {
    (void)c; (void)z;
    return nz ? fmi3Error : fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    Inst *s = (Inst *)c;
    if (nx != FDITK_NX) return fmi3Error;
    memcpy(x, s->v + FDITK_VR_X, sizeof(double) * FDITK_NX);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nom[], size_t nx) {
    size_t i;
    (void)c;
    for (i = 0; i < nx; i++) nom[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    (void)c; *n = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    (void)c; *n = FDITK_NX;
    return fmi3OK;
}

/* co-simulation */
fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3OK; }

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                    const fmi3Int32 order[], fmi3Float64 values[],
                                    size_t nv) {
    (void)c; (void)vr; (void)order; (void)values; (void)nv;
    return n ? fmi3Error : fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 H, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventNeeded, fmi3Boolean *terminate,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastTime) {
    Inst *s = (Inst *)c;
    int bad;
    (void)noSetPrior;
    s->v[0] = t;
    bad = advance(s, H);
    if (eventNeeded) *eventNeeded = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastTime) *lastTime = s->v[0];
    return bad ? fmi3Error : fmi3OK;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock,
                                      fmi3Float64 t) {
    (void)c; (void)clock; (void)t;
    return fmi3Error;
}

#endif
