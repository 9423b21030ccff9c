#include "ligament.h"

#include "p2p.h"

sd_status ligament_params_load(const json_t *constants, const char *where, ligament_params *p, sd_error *err)
{
    sd_status s;
    if ((s = constants_value(constants, "ligament", "stiffness", "N/mm^2", &p->stiffness, where, err)) ||
        (s = constants_value(constants, "ligament", "mean_csa", "mm^2", &p->mean_csa, where, err)))
        return s;
    if (!(p->stiffness >= 0) || !(p->mean_csa > 0))
        return sd_fail(err, SD_EDATA, "%s: ligament: need stiffness >= 0 and mean_csa > 0", where);
    return SD_OK;
}

double ligament_force(const ligament_params *p, double csa_string, double l0, double r)
{
    double x = r - l0;
    return x > 0 ? csa_string / p->mean_csa * p->stiffness * x * x : 0;    /* eq. 3.64 */
}

void ligament_eval(const ligament_params *p, const ligament_row *rows, size_t n, const double *l0, xform pose,
                   ligament_out *out, vec3 *F, vec3 *M)
{
    *F = vec3_make(0, 0, 0);
    *M = vec3_make(0, 0, 0);
    for (size_t i = 0; i < n; i++) {
        p2p_line g = p2p_geometry(rows[i].prox, rows[i].dist, pose);
        double f = ligament_force(p, rows[i].csa / rows[i].strings, l0[i], g.r);   /* CSA per string */
        vec3 fv, mv;
        p2p_load(&g, pose, f, &fv, &mv);
        *F = vec3_add(*F, fv);
        *M = vec3_add(*M, mv);
        if (out) {
            out[i].r = g.r;
            out[i].deflection = g.r - l0[i];
            out[i].force = f;
            out[i].f = fv;
            out[i].m = mv;
        }
    }
}
