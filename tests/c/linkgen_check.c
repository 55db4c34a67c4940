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
 * and the same through the per-linkage symbols of reverse_six_bar (Model F), without ids:
 *   k q[3] qd[3] qdd[3]                                -> as K
 *   d q[3] qd[3] qdd[3] f_lift f_tilt phi_r phi0       -> as D
 *   s delay                                            -> as S
 *   p t s_v l_lift l_tilt f_lift f_tilt phi0 phi_r     -> as P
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

static int read_forces(double x[4]) {
    return scanf("%lf %lf %lf %lf", &x[0], &x[1], &x[2], &x[3]) == 4;
}

static int read_sample(LinkgenSample *x) {
    return scanf("%lf %lf %lf %lf %lf %lf %lf %lf", &x->t, &x->s_v, &x->l_lift, &x->l_tilt, &x->f_lift,
                 &x->f_tilt, &x->phi0, &x->phi_r) == 8;
}

static void print_joint(const LinkgenJointMotion *j) {
    for (int i = 0; i < 3; i++) printf(" %.17g", j->q[i]);
    for (int i = 0; i < 3; i++) printf(" %.17g", j->qd[i]);
    for (int i = 0; i < 3; i++) printf(" %.17g", j->qdd[i]);
    printf("\n");
}

static void print_estimate(const LinkgenEstimate *e) {
    printf(" %.17g %.17g %.17g %.17g\n", e->f_vehicle, e->f_buck_x0, e->f_buck_y0, e->m_buck3);
}

static void print_output(const LinkgenOutput *o) {
    printf(" %.17g %d %.17g %.17g %.17g %.17g %.17g\n", o->t, (int)o->has_estimate, o->estimate.f_vehicle,
           o->estimate.f_buck_x0, o->estimate.f_buck_y0, o->estimate.m_buck3, o->cond);
}

/* The per-linkage symbols of reverse_six_bar's Model F: tags k, d, s, p. */
static int per_linkage(const char *cmd, uint32_t lk, LinkgenStreaming **stream) {
    uint32_t detail = 0;
    if (strcmp(cmd, "k") == 0) {
        LinkgenDriveMotion m;
        LinkgenJointMotion j;
        memset(&j, 0, sizeof j);
        if (!read_motion(&m)) return 2;
        int32_t s = linkgen_reverse_six_bar_phi_k2(&m, &j, &detail);
        print_status('k', lk, s, detail);
        print_joint(&j);
    } else if (strcmp(cmd, "d") == 0) {
        LinkgenDriveMotion m;
        LinkgenEstimate e;
        double x[4];
        memset(&e, 0, sizeof e);
        if (!read_motion(&m) || !read_forces(x)) return 2;
        int32_t s = linkgen_reverse_six_bar_model_f_phi_d2(&m, x[0], x[1], x[2], x[3], &e, &detail);
        print_status('d', lk, s, detail);
        print_estimate(&e);
    } else if (strcmp(cmd, "s") == 0) {
        unsigned delay;
        if (scanf("%u", &delay) != 1) return 2;
        linkgen_streaming_free(*stream);
        *stream = linkgen_reverse_six_bar_model_f_streaming_new(delay);
        printf("s %s\n", *stream ? "ok" : "null");
    } else if (strcmp(cmd, "p") == 0) {
        LinkgenSample x;
        LinkgenOutput o;
        memset(&o, 0, sizeof o);
        if (!read_sample(&x)) return 2;
        int32_t s = linkgen_reverse_six_bar_model_f_streaming_push(*stream, &x, &o, &detail);
        print_status('p', lk, s, detail);
        print_output(&o);
    } else {
        return 4;
    }
    return 0;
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
    printf(" %u", (unsigned)detail);
    /* A per-variant push refuses a handle of another variant. */
    LinkgenStreaming *other = linkgen_reverse_six_bar_model_1_streaming_new(25);
    LinkgenSample x;
    LinkgenOutput o;
    memset(&x, 0, sizeof x);
    printf(" %d", (int)linkgen_reverse_six_bar_model_f_streaming_push(other, &x, &o, NULL));
    printf(" %d\n", (int)linkgen_reverse_six_bar_model_1_streaming_push(other, &x, &o, NULL));
    linkgen_streaming_free(other);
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
            print_joint(&j);
        } else if (strcmp(cmd, "D") == 0) {
            LinkgenDriveMotion m;
            LinkgenEstimate e;
            memset(&e, 0, sizeof e);
            double x[4];
            if (scanf("%63s %63s", linkage, variant) != 2 || !read_motion(&m) || !read_forces(x)) return 2;
            if (!ids(linkage, variant, &lk, &var)) return 3;
            int32_t s = linkgen_phi_d2(var, &m, x[0], x[1], x[2], x[3], &e, &detail);
            print_status('D', lk, s, detail);
            print_estimate(&e);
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
            if (!read_sample(&x)) return 2;
            int32_t s = linkgen_streaming_push(stream, &x, &o, &detail);
            print_status('P', stream_linkage, s, detail);
            print_output(&o);
        } else if (strcmp(cmd, "N") == 0) {
            if (!ids("reverse_six_bar", "model_f", &lk, &var)) return 3;
            null_checks();
        } else {
            if (!ids("reverse_six_bar", NULL, &lk, NULL)) return 3;
            int r = per_linkage(cmd, lk, &stream);
            if (r != 0) return r;
            if (strcmp(cmd, "s") == 0) stream_linkage = lk;
        }
    }
    linkgen_streaming_free(stream);
    return 0;
}
