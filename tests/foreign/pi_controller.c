/* A decentralised PI controller per pressure region with a demand split, written against
 * the FMI 2.0 headers fmpy installs, as an outside engineer would write one (after the
 * Modelica Reference-FMUs): none of our code. The test compiles it with the geometry's
 * sizes and the region of each well (-DN_REGIONS, -DN_WELLS, -DWELL_REGIONS={...}).
 *
 * Inputs: p_meas[i] [Pa] (our y_u, mapped in [connections]), y_R[1] [1/s], r_u[i] [Pa],
 * r_R[1] [1/s], D[1] [m3/s]. Outputs: Q[j] [m3/s]. Parameters Kp, Ki.
 *
 *   e_i = r_u[i] - p_meas[i],   I_i += e_i h at each fmi2DoStep (the inputs are the
 *   samples at its end),   v_i = Kp e_i + Ki I_i,
 *   Q_j = D / n + v_{region(j)} / n_{region(j)} - (sum_i v_i) / n,
 *
 * with region(j) = -1 for a well outside every pressure region (its Q_j has no v term).
 * Sum_j Q_j = D exactly up to round-off, whatever the v.
 */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_P = 0, VR_YR = VR_P + N_REGIONS, VR_R = VR_YR + 1, VR_RR = VR_R + N_REGIONS,
       VR_D = VR_RR + 1, VR_Q = VR_D + 1, VR_KP = VR_Q + N_WELLS, VR_KI = VR_KP + 1,
       N_VR = VR_KI + 1 };
static const int region_of[N_WELLS] = WELL_REGIONS;

typedef struct {
    double v[N_VR];
    double integral[N_REGIONS];
} Pi;

static void outputs(Pi *c)
{
    double v[N_REGIONS], total = 0.0;
    int count[N_REGIONS] = {0};
    for (int j = 0; j < N_WELLS; j++)
        if (region_of[j] >= 0)
            count[region_of[j]]++;
    for (int i = 0; i < N_REGIONS; i++) {
        double e = c->v[VR_R + i] - c->v[VR_P + i];
        v[i] = c->v[VR_KP] * e + c->v[VR_KI] * c->integral[i];
        total += v[i];
    }
    for (int j = 0; j < N_WELLS; j++) {
        double q = c->v[VR_D] / N_WELLS - total / N_WELLS;
        if (region_of[j] >= 0)
            q += v[region_of[j]] / count[region_of[j]];
        c->v[VR_Q + j] = q;
    }
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging)
{
    (void)name; (void)guid; (void)resources; (void)cb; (void)visible; (void)logging;
    if (type != fmi2CoSimulation)
        return NULL;
    Pi *c = calloc(1, sizeof(Pi));
    c->v[VR_KP] = 1e-6;
    c->v[VR_KI] = 1e-13;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String s[])
{ (void)c; (void)on; (void)n; (void)s; return fmi2OK; }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_on, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_on, fmi2Real stop)
{ (void)c; (void)tol_on; (void)tol; (void)start; (void)stop_on; (void)stop; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { outputs(c); return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c)
{
    Pi *p = c;
    memset(p, 0, sizeof *p);
    p->v[VR_KP] = 1e-6;
    p->v[VR_KI] = 1e-13;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    Pi *p = c;
    outputs(p);  /* the outputs of the inputs as they are now */
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR)
            return fmi2Error;
        v[k] = p->v[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[])
{
    Pi *p = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR || (vr[k] >= VR_Q && vr[k] < VR_KP))
            return fmi2Error;
        p->v[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set)
{
    (void)t; (void)no_set;
    Pi *p = c;
    for (int i = 0; i < N_REGIONS; i++)
        p->integral[i] += (p->v[VR_R + i] - p->v[VR_P + i]) * h;
    outputs(p);
    return fmi2OK;
}

/* what this FMU does not do */
#define REFUSE(...) { return fmi2Error; }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) REFUSE()
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) REFUSE()
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) REFUSE()
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) REFUSE()
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) REFUSE()
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) REFUSE()
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) REFUSE()
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) REFUSE()
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) REFUSE()
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) REFUSE()
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) REFUSE()
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) REFUSE()
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[]) REFUSE()
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) REFUSE()
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) REFUSE()
fmi2Status fmi2CancelStep(fmi2Component c) REFUSE()
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) REFUSE()
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) REFUSE()
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) REFUSE()
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) REFUSE()
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) REFUSE()
