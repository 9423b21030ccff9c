/* Muscle strings (SPEC §6.2): c1, c2, F_l, F_P and the two-string
 * averaging against values computed by hand from the formulas, zero
 * activation giving only passive force, and the force acting from the
 * distal towards the proximal attachment (with its moment about the MC1
 * origin). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "muscle.h"
#include "tables.h"

static const muscle_row *find(const muscle_row *r, size_t n, const char *name, size_t *idx)
{
    for (size_t i = 0; i < n; i++)
        if (strcmp(r[i].name, name) == 0) {
            if (idx)
                *idx = i;
            return &r[i];
        }
    return NULL;
}

static double dist(const double a[3], vec3 b)
{
    return sqrt((a[0] - b.x) * (a[0] - b.x) + (a[1] - b.y) * (a[1] - b.y) + (a[2] - b.z) * (a[2] - b.z));
}

int main(void)
{
    char path[4096];
    sd_error err;
    json_t *constants;
    muscle_params p;
    snprintf(path, sizeof path, "%s/constants.json", tables_data_dir());
    CHECK(constants_read(path, &constants, &err) == SD_OK);
    CHECK(muscle_params_load(constants, path, &p, &err) == SD_OK);
    CHECK(p.force_velocity == 0);
    muscle_row *rows;
    size_t n;
    snprintf(path, sizeof path, "%s/muscles.csv", tables_data_dir());
    CHECK(muscle_table_read(path, &rows, &n, &err) == SD_OK);
    CHECK(n == 11);

    /* c1, c2 (eq. 3.58 with 0.87): by hand c1 = ln(0.87/0.065)/0.3 */
    const double S = 0.354, c1_hand = log(0.87 / 0.065) / 0.3;
    size_t ifpl = 0;
    const muscle_row *fpl = find(rows, n, "FPL", &ifpl);
    CHECK(fpl != NULL);
    double fmax = muscle_fmax(&p, fpl->pcsa), c1, c2;
    muscle_passive_coefficients(&p, fmax, &c1, &c2);
    printf("FPL: F_max = %.6f N (208 mm^2 * 0.354), c1 = %.6f (hand %.6f, SPEC ~8.648), c2 = %.6f (hand %.6f)\n", fmax,
           c1, c1_hand, c2, log(0.065 * 208 * S));
    CHECK_NEAR(fmax, 208 * S, 1e-12);
    CHECK_NEAR(c1, c1_hand, 1e-12);
    CHECK_NEAR(c1, 8.648, 1e-3);
    CHECK_NEAR(c2, log(0.065 * 208 * S), 1e-12);
    /* F_P at the calibration points and at eps0 = -0.1363 */
    double fp0 = muscle_passive(c1, c2, 0), fp3 = muscle_passive(c1, c2, 0.3);
    double eps0 = log(0.02 / 0.065) / c1, fpe = muscle_passive(c1, c2, -0.1363);
    printf("F_P(0) = %.6f F_max, F_P(0.3) = %.6f F_max, eps0 = ln(0.02/0.065)/c1 = %.6f, F_P(-0.1363) = %.6f F_max\n",
           fp0 / fmax, fp3 / fmax, eps0, fpe / fmax);
    CHECK_NEAR(fp0 / fmax, 0.065, 1e-12);
    CHECK_NEAR(fp3 / fmax, 0.87, 1e-12);
    CHECK_NEAR(eps0, -0.1363, 5e-5);
    CHECK_NEAR(fpe / fmax, 0.02, 2e-5);
    CHECK_NEAR(muscle_passive(c1, c2, eps0) / fmax, 0.02, 1e-12);
    /* an AD string at its lower bound in the equilibrium: 2 F_i = 0.04 F_max -> -0.0561 (SPEC §7.1) */
    CHECK_NEAR(log(0.04 / 0.065) / c1, -0.0561, 5e-5);

    /* F_l (Kaufman): FPL (i_a 0.24) at eps = -0.1363 keeps about 10 %;
     * by hand: lambda = 1 - 0.1363/0.24 = 0.432083, x = (lambda - 0.96343)/0.35327 */
    double lam = 1 - 0.1363 / 0.24, x = (lam - 0.96343) / 0.35327, fl_hand = exp(-x * x);
    double fl = muscle_force_length(&p, -0.1363, fpl->ia);
    printf("F_l(FPL, eps = -0.1363) = %.6f (hand %.6f, SPEC ~0.104)\n", fl, fl_hand);
    CHECK_NEAR(fl, fl_hand, 1e-12);
    CHECK_NEAR(fl, 0.104, 5e-4);
    CHECK_NEAR(muscle_force_length(&p, (0.96343 - 1) * 0.5, 0.5), 1.0, 1e-12);   /* the optimum */
    x = (1 - 0.96343) / 0.35327;
    CHECK_NEAR(muscle_force_length(&p, 0, 0.31), exp(-x * x), 1e-12);           /* EPL at eps = 0: 0.98934 */
    CHECK_NEAR(exp(-x * x), 0.98934, 1e-5);

    /* F_v (eq. 2.6) only when switched on */
    CHECK(muscle_force_velocity(&p, -1.0) == 1);
    muscle_params pv = p;
    pv.force_velocity = 1;
    double fv0 = muscle_force_velocity(&pv, 0), fvl = muscle_force_velocity(&pv, 1.0), fvs = muscle_force_velocity(&pv, -1.0);
    printf("F_v (eps'_max = 2.5/s): at rest %.5f, lengthening 1/s %.5f, shortening 1/s %.5f\n", fv0, fvl, fvs);
    CHECK_NEAR(fv0, 0.1433 / (0.1074 + exp(-1.409 * sinh(1.6))), 1e-12);
    CHECK(fvl > fv0 && fvs < fv0 && fvs > 0);

    /* A set at a reference pose; strains and forces by hand */
    xform ref = xform_make(mat3_axis_angle(vec3_make(0.3, 1, -0.2), 0.2), vec3_make(0.5, 21.0, -0.3));
    muscle_set ms;
    CHECK(muscle_set_init(&ms, rows, n, &p, ref, &err) == SD_OK);
    for (size_t i = 0; i < n; i++)
        ms.eps0[i] = -0.01 * (double)i;     /* distinct initial strains */
    double *alpha = calloc(n, sizeof *alpha);
    muscle_out *out = calloc(n, sizeof *out);
    CHECK(muscle_set_activation(&ms, "AD", 0.7, alpha) == 4);
    CHECK(muscle_set_activation(&ms, "FPL", 0.4, alpha) == 1);
    xform pose = xform_mul(ref, xform_make(mat3_axis_angle(vec3_make(1, 0.2, 0.5), 0.05), vec3_make(0.4, -0.8, 0.6)));
    vec3 F, M, zero = vec3_make(0, 0, 0);
    muscle_set_eval(&ms, pose, zero, zero, alpha, out, &F, &M);
    vec3 Fsum = zero, Msum = zero;
    double worst_dir = 0, worst_force = 0;
    for (size_t i = 0; i < n; i++) {
        const muscle_row *r = &rows[i];
        vec3 d = xform_point(pose, vec3_make(r->dist[0], r->dist[1], r->dist[2]));
        vec3 pr = vec3_make(r->prox[0], r->prox[1], r->prox[2]);
        double rr = vec3_norm(vec3_sub(pr, d));
        double r0 = dist(r->prox, xform_point(ref, vec3_make(r->dist[0], r->dist[1], r->dist[2])));
        double eps = (rr - r0) / r->l0 + ms.eps0[i], share = 1;
        size_t j;
        if (r->pair[0]) {   /* eq. 3.59 by hand */
            for (j = 0; j < n; j++)
                if (j != i && strcmp(rows[j].pair, r->pair) == 0)
                    break;
            const muscle_row *q = &rows[j];
            double rj = dist(q->prox, xform_point(pose, vec3_make(q->dist[0], q->dist[1], q->dist[2])));
            double r0j = dist(q->prox, xform_point(ref, vec3_make(q->dist[0], q->dist[1], q->dist[2])));
            eps = ((rr - r0) + (rj - r0j)) / (2 * r->l0) + 0.5 * (ms.eps0[i] + ms.eps0[j]);
            share = 0.5;
        }
        double fm = r->pcsa * S, lf = 1 + eps / r->ia, z = (lf - 0.96343) / 0.35327;
        double cc1 = log(0.87 / 0.065) / 0.3, cc2 = log(0.065 * fm);
        double want = share * (alpha[i] * fm * exp(-z * z) + exp(cc1 * eps + cc2));   /* eq. 3.52-3.60 */
        double e = fabs(out[i].force - want) / want;
        worst_force = e > worst_force ? e : worst_force;
        CHECK_NEAR(out[i].strain, eps, 1e-12);
        /* direction: distal -> proximal */
        vec3 u = vec3_scale(vec3_sub(pr, d), 1 / rr);
        double dev = vec3_norm(vec3_sub(out[i].f, vec3_scale(u, want)));
        worst_dir = dev > worst_dir ? dev : worst_dir;
        vec3 m = vec3_cross(vec3_sub(d, xform_trans(pose)), out[i].f);
        CHECK(vec3_norm(vec3_sub(m, out[i].m)) <= 1e-12 * (1 + vec3_norm(m)));
        Fsum = vec3_add(Fsum, out[i].f);
        Msum = vec3_add(Msum, out[i].m);
        printf("  %-4s eps %+.5f  F_A %8.4f N  F_P %8.4f N  F %8.4f N (hand %8.4f)\n", r->name, out[i].strain,
               out[i].active, out[i].passive, out[i].force, want);
    }
    printf("largest relative force error vs hand %.2e, largest direction error %.2e N\n", worst_force, worst_dir);
    CHECK(worst_force < 1e-12);
    CHECK(worst_dir < 1e-10);
    CHECK(vec3_norm(vec3_sub(F, Fsum)) < 1e-10 && vec3_norm(vec3_sub(M, Msum)) < 1e-9);
    /* the strings of a pair share one strain */
    size_t a1, a2, a3, a4;
    find(rows, n, "AD1", &a1);
    find(rows, n, "AD2", &a2);
    find(rows, n, "AD3", &a3);
    find(rows, n, "AD4", &a4);
    CHECK(out[a1].strain == out[a2].strain && out[a3].strain == out[a4].strain && out[a1].strain != out[a3].strain);

    /* activation 0: only passive force */
    memset(alpha, 0, n * sizeof *alpha);
    muscle_set_eval(&ms, pose, zero, zero, alpha, out, &F, &M);
    int passive_only = 1;
    for (size_t i = 0; i < n; i++)
        passive_only &= out[i].active == 0 && out[i].force == out[i].passive && out[i].passive > 0;
    CHECK(passive_only);
    printf("activation 0: every string passive only: %s\n", passive_only ? "yes" : "NO");
    /* at the reference pose the strain is eps0 (and the pair's mean of them) */
    muscle_set_eval(&ms, ref, zero, zero, alpha, out, &F, &M);
    CHECK_NEAR(out[ifpl].strain, ms.eps0[ifpl], 1e-12);
    CHECK_NEAR(out[a1].strain, 0.5 * (ms.eps0[a1] + ms.eps0[a2]), 1e-12);

    /* force-velocity: lengthening FPL raises the active force */
    muscle_set mv;
    CHECK(muscle_set_init(&mv, rows, n, &pv, ref, &err) == SD_OK);
    muscle_set_activation(&mv, "FPL", 1.0, alpha);
    vec3 dpt = xform_point(ref, vec3_make(fpl->dist[0], fpl->dist[1], fpl->dist[2]));
    vec3 away = vec3_unit(vec3_sub(dpt, vec3_make(fpl->prox[0], fpl->prox[1], fpl->prox[2])));
    muscle_set_eval(&mv, ref, vec3_scale(away, 100.0), zero, alpha, out, &F, &M);   /* 100 mm/s lengthening */
    double rate_hand = 100.0 / fpl->l0;
    printf("FPL lengthening at 100 mm/s: strain rate %.5f 1/s (hand %.5f), F_v %.5f\n", out[ifpl].strain_rate,
           rate_hand, out[ifpl].fv);
    CHECK_NEAR(out[ifpl].strain_rate, rate_hand, 1e-9);
    CHECK(out[ifpl].fv > fv0);

    muscle_set_free(&mv);
    muscle_set_free(&ms);
    free(alpha);
    free(out);
    free(rows);
    json_decref(constants);
    return check_done("test_muscle");
}
