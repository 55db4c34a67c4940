/* A small C client of include/linkgen.h, driven by capi/tests/c_abi.rs.
 *
 * Reads commands from stdin, one a line, and prints one result line each
 * (doubles as %.17g, so they round-trip):
 *   K linkage  q[3] qd[3] qdd[3]                       -> K status detail text joint[9]
 *   D linkage variant  q[3] qd[3] qdd[3] f_lift f_tilt phi_r phi0
 *                                                      -> D status detail text estimate[4]
 *   S linkage variant delay                            -> S ok|null   (a new streaming estimator)
 *   P t s_v l_lift l_tilt f_lift f_tilt phi0 phi_r     -> P status detail text t has_est estimate[4] cond
 *   N                                                  -> N status... (NULL and unknown-id checks)
 * The streaming estimator is freed at the end. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "linkgen.h"

static void print_status(char tag, uint32_t linkage, int32_t status, uint32_t detail) {
    char text[128];
    size_t n = linkgen_status_text(linkage, status, detail, text, sizeof text);
    printf("%c %d %u %s", tag, (int)status, (unsigned)detail, n > 0 ? text : "-");
}

static int ids(const char *linkage, const char *variant, uint32_t *lk, uint32_t *var) {
    if (linkgen_linkage_id(linkage, lk) != LINKGEN_OK) return 0;
    return variant == NULL || linkgen_variant_id(*lk, variant, var) == LINKGEN_OK;
}

static int read_motion(LinkgenDriveMotion *m) {
    double *v[9] = {&m->q[0], &m->q[1], &m->q[2], &m->qd[0], &m->qd[1], &m->qd[2],
                    &m->qdd[0], &m->qdd[1], &m->qdd[2]};
    for (int i = 0; i < 9; i++)
        if (scanf("%lf", v[i]) != 1) return 0;
    return 1;
}

static void null_checks(void) {
    uint32_t lk = 0, var = 0, detail = 7;
    LinkgenDriveMotion m;
    LinkgenEstimate e;
    LinkgenJointMotion j;
    memset(&m, 0, sizeof m);
    printf("N %d", (int)linkgen_linkage_id(NULL, &lk));
    printf(" %d", (int)linkgen_linkage_id("no_such_linkage", &lk));
    printf(" %d", (int)linkgen_phi_d2(0, NULL, 0, 0, 0, 0, &e, &detail));
    printf(" %d", (int)linkgen_phi_d2(0, &m, 0, 0, 0, 0, NULL, NULL));
    printf(" %d", (int)linkgen_phi_d2(0xffffff, &m, 0, 0, 0, 0, &e, NULL));
    printf(" %d", (int)linkgen_phi_k2(0, NULL, &j, NULL));
    printf(" %d", (int)linkgen_streaming_push(NULL, NULL, NULL, NULL));
    printf(" %d", linkgen_streaming_new(0xffffff, 0) == NULL);
    printf(" %d", linkgen_streaming_new(var, LINKGEN_STREAMING_WINDOW) == NULL);
    printf(" %u\n", (unsigned)detail);
}

int main(void) {
    char cmd[8], linkage[64], variant[64];
    LinkgenStreaming *stream = NULL;
    uint32_t stream_linkage = 0;
    while (scanf("%7s", cmd) == 1) {
        uint32_t lk = 0, var = 0, detail = 0;
        if (strcmp(cmd, "K") == 0) {
            LinkgenDriveMotion m;
            LinkgenJointMotion j;
            memset(&j, 0, sizeof j);
            if (scanf("%63s", linkage) != 1 || !read_motion(&m) || !ids(linkage, NULL, &lk, NULL)) return 2;
            int32_t s = linkgen_phi_k2(lk, &m, &j, &detail);
            print_status('K', lk, s, detail);
            for (int i = 0; i < 3; i++) printf(" %.17g", j.q[i]);
            for (int i = 0; i < 3; i++) printf(" %.17g", j.qd[i]);
            for (int i = 0; i < 3; i++) printf(" %.17g", j.qdd[i]);
            printf("\n");
        } else if (strcmp(cmd, "D") == 0) {
            LinkgenDriveMotion m;
            LinkgenEstimate e;
            memset(&e, 0, sizeof e);
            double f_lift, f_tilt, phi_r, phi0;
            if (scanf("%63s %63s", linkage, variant) != 2 || !read_motion(&m)) return 2;
            if (scanf("%lf %lf %lf %lf", &f_lift, &f_tilt, &phi_r, &phi0) != 4) return 2;
            if (!ids(linkage, variant, &lk, &var)) return 3;
            int32_t s = linkgen_phi_d2(var, &m, f_lift, f_tilt, phi_r, phi0, &e, &detail);
            print_status('D', lk, s, detail);
            printf(" %.17g %.17g %.17g %.17g\n", e.f_vehicle, e.f_buck_x0, e.f_buck_y0, e.m_buck3);
        } else if (strcmp(cmd, "S") == 0) {
            unsigned delay;
            if (scanf("%63s %63s %u", linkage, variant, &delay) != 3) return 2;
            if (!ids(linkage, variant, &lk, &var)) return 3;
            linkgen_streaming_free(stream);
            stream = linkgen_streaming_new(var, delay);
            stream_linkage = lk;
            printf("S %s\n", stream ? "ok" : "null");
        } else if (strcmp(cmd, "P") == 0) {
            LinkgenSample x;
            LinkgenOutput o;
            memset(&o, 0, sizeof o);
            if (scanf("%lf %lf %lf %lf %lf %lf %lf %lf", &x.t, &x.s_v, &x.l_lift, &x.l_tilt, &x.f_lift,
                      &x.f_tilt, &x.phi0, &x.phi_r) != 8)
                return 2;
            int32_t s = linkgen_streaming_push(stream, &x, &o, &detail);
            print_status('P', stream_linkage, s, detail);
            printf(" %.17g %d %.17g %.17g %.17g %.17g %.17g\n", o.t, (int)o.has_estimate, o.estimate.f_vehicle,
                   o.estimate.f_buck_x0, o.estimate.f_buck_y0, o.estimate.m_buck3, o.cond);
        } else if (strcmp(cmd, "N") == 0) {
            if (!ids("reverse_six_bar", "model_f", &lk, &var)) return 3;
            null_checks();
        } else {
            return 4;
        }
    }
    linkgen_streaming_free(stream);
    return 0;
}
