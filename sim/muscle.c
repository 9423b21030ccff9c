#include "muscle.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "p2p.h"

sd_status muscle_params_load(const json_t *constants, const char *where, muscle_params *p, sd_error *err)
{
    sd_status s;
    memset(p, 0, sizeof *p);
    if ((s = constants_value(constants, "muscle", "specific_tension", "N/mm^2", &p->specific_tension, where, err)) ||
        (s = constants_value(constants, "muscle", "passive_at_zero_strain", "1", &p->passive_zero, where, err)) ||
        (s = constants_value(constants, "muscle", "passive_at_strain_0_3", "1", &p->passive_030, where, err)) ||
        (s = constants_value(constants, "muscle", "force_length_centre", "1", &p->fl_centre, where, err)) ||
        (s = constants_value(constants, "muscle", "force_length_width", "1", &p->fl_width, where, err)) ||
        (s = constants_value(constants, "muscle", "max_strain_rate", "1/s", &p->max_strain_rate, where, err)))
        return s;
    if (!(p->specific_tension > 0) || !(p->passive_zero > 0) || !(p->passive_030 > 0) || !(p->fl_width > 0) ||
        !(p->max_strain_rate > 0))
        return sd_fail(err, SD_EDATA, "%s: muscle: constants must be positive", where);
    return SD_OK;
}

double muscle_fmax(const muscle_params *p, double pcsa)
{
    return pcsa * p->specific_tension;                              /* eq. 2.7 */
}

double muscle_force_length(const muscle_params *p, double eps, double ia)
{
    double lf = 1 + eps / ia;           /* fibre stretch with a rigid tendon (SPEC §6.2; eq. 2.5 garbled) */
    double x = (lf - p->fl_centre) / p->fl_width;
    return exp(-x * x);
}

double muscle_force_velocity(const muscle_params *p, double strain_rate)
{
    if (!p->force_velocity)
        return 1;
    double eta = strain_rate / p->max_strain_rate;
    return 0.1433 / (0.1074 + exp(-1.409 * sinh(3.2 * eta + 1.6)));     /* eq. 2.6 */
}

void muscle_passive_coefficients(const muscle_params *p, double fmax, double *c1, double *c2)
{
    *c2 = log(p->passive_zero * fmax);                              /* eq. 3.58 (0.87: SPEC §6.2) */
    *c1 = log(p->passive_030 / p->passive_zero) / 0.3;
}

double muscle_passive(double c1, double c2, double eps)
{
    return exp(c1 * eps + c2);                                      /* eq. 3.56 */
}

void muscle_set_free(muscle_set *s)
{
    free(s->partner);
    free(s->r0);
    free(s->eps0);
    free(s->fmax);
    free(s->c1);
    free(s->c2);
    memset(s, 0, sizeof *s);
}

sd_status muscle_set_init(muscle_set *s, const muscle_row *rows, size_t n, const muscle_params *p,
                          xform reference_pose, sd_error *err)
{
    memset(s, 0, sizeof *s);
    s->n = n;
    s->rows = rows;
    s->p = *p;
    s->partner = malloc((n + 1) * sizeof *s->partner);
    s->r0 = malloc((n + 1) * sizeof *s->r0);
    s->eps0 = calloc(n + 1, sizeof *s->eps0);
    s->fmax = malloc((n + 1) * sizeof *s->fmax);
    s->c1 = malloc((n + 1) * sizeof *s->c1);
    s->c2 = malloc((n + 1) * sizeof *s->c2);
    if (!s->partner || !s->r0 || !s->eps0 || !s->fmax || !s->c1 || !s->c2) {
        muscle_set_free(s);
        return sd_fail(err, SD_EFAIL, "out of memory for %zu muscle strings", n);
    }
    for (size_t i = 0; i < n; i++) {
        s->partner[i] = -1;
        for (size_t j = 0; j < n; j++)
            if (j != i && rows[i].pair[0] && strcmp(rows[i].pair, rows[j].pair) == 0)
                s->partner[i] = (long)j;
        if (rows[i].pair[0] && s->partner[i] < 0) {
            sd_fail(err, SD_EDATA, "muscle string %s: pair %s has no second string", rows[i].name, rows[i].pair);
            muscle_set_free(s);
            return SD_EDATA;
        }
        s->r0[i] = p2p_geometry(rows[i].prox, rows[i].dist, reference_pose).r;
        s->fmax[i] = muscle_fmax(p, rows[i].pcsa);
        muscle_passive_coefficients(p, s->fmax[i], &s->c1[i], &s->c2[i]);
    }
    return SD_OK;
}

size_t muscle_set_activation(const muscle_set *s, const char *muscle, double a, double *alpha)
{
    size_t k = 0;
    for (size_t i = 0; i < s->n; i++)
        if (strcmp(s->rows[i].muscle, muscle) == 0) {
            alpha[i] = a;
            k++;
        }
    return k;
}

void muscle_set_eval(const muscle_set *s, xform pose, vec3 v, vec3 w, const double *alpha, muscle_out *out,
                     vec3 *F, vec3 *M)
{
    *F = vec3_make(0, 0, 0);
    *M = vec3_make(0, 0, 0);
    for (size_t i = 0; i < s->n; i++) {
        const muscle_row *row = &s->rows[i];
        p2p_line g = p2p_geometry(row->prox, row->dist, pose);
        double eps = (g.r - s->r0[i]) / row->l0 + s->eps0[i];       /* eq. 3.55 */
        double rate = s->p.force_velocity ? p2p_rate(&g, pose, v, w) / row->l0 : 0;
        double share = 1;
        long j = s->partner[i];
        if (j >= 0) {   /* eq. 3.59: the pair's mean strain; eq. 3.60: half each */
            const muscle_row *rj = &s->rows[j];
            p2p_line gj = p2p_geometry(rj->prox, rj->dist, pose);
            eps = 0.5 * (eps + (gj.r - s->r0[j]) / rj->l0 + s->eps0[j]);
            if (s->p.force_velocity)
                rate = 0.5 * (rate + p2p_rate(&gj, pose, v, w) / rj->l0);
            share = 0.5;
        }
        double fl = muscle_force_length(&s->p, eps, row->ia), fv = muscle_force_velocity(&s->p, rate);
        double fa = share * alpha[i] * s->fmax[i] * fl * fv;       /* eq. 3.54, 3.60 */
        double fp = share * muscle_passive(s->c1[i], s->c2[i], eps); /* eq. 3.56, 3.60 */
        vec3 fvec, mvec;
        p2p_load(&g, pose, fa + fp, &fvec, &mvec);                 /* eq. 3.52-3.53 */
        *F = vec3_add(*F, fvec);
        *M = vec3_add(*M, mvec);
        if (out) {
            out[i].r = g.r;
            out[i].strain = eps;
            out[i].strain_rate = rate;
            out[i].fl = fl;
            out[i].fv = fv;
            out[i].active = fa;
            out[i].passive = fp;
            out[i].force = fa + fp;
            out[i].f = fvec;
            out[i].m = mvec;
        }
    }
}
