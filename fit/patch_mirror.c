#include "patch_mirror.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static vec3 frame_local(const parab_fit *f, const double *p)
{
    vec3 d = vec3_make(p[0] - f->origin.x, p[1] - f->origin.y, p[2] - f->origin.z);
    return vec3_make(vec3_dot(d, f->x), vec3_dot(d, f->y), vec3_dot(d, f->z));
}

sd_status patch_mirror_complete(const mesh *tz, const artic_patch *vs, const parab_fit *f, double bin, double tol,
                                uint32_t **index, size_t *n, sd_error *err)
{
    *index = NULL;
    *n = 0;
    if (!(bin > 0.0) || !(tol > 0.0))
        return sd_fail(err, SD_EUSAGE, "mirror completion: bin (%g mm) and tolerance (%g mm) must be > 0", bin, tol);
    if (!vs->n)
        return sd_fail(err, SD_EDATA, "mirror completion: V_S is empty");
    /* the cells of V_S in the paraboloid frame's xy-plane, a dense grid
     * over V_S's extent */
    double lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    for (size_t i = 0; i < vs->n; i++) {
        vec3 l = frame_local(f, vs->p + 3 * i);
        lo[0] = fmin(lo[0], l.x), hi[0] = fmax(hi[0], l.x);
        lo[1] = fmin(lo[1], l.y), hi[1] = fmax(hi[1], l.y);
    }
    double c0[2] = {floor(lo[0] / bin), floor(lo[1] / bin)};
    double span[2] = {floor(hi[0] / bin) - c0[0] + 1.0, floor(hi[1] / bin) - c0[1] + 1.0};
    if (!(span[0] * span[1] <= 1e8))
        return sd_fail(err, SD_EDATA, "mirror completion: V_S spans %.0f x %.0f cells of %g mm; too many", span[0],
                       span[1], bin);
    size_t nx = (size_t)span[0], ny = (size_t)span[1];
    unsigned char *occ = calloc(nx * ny, 1), *in = calloc(tz->nv ? tz->nv : 1, 1);
    uint32_t *out = malloc((tz->nv ? tz->nv : 1) * sizeof *out);
    if (!occ || !in || !out) {
        free(occ), free(in), free(out);
        return sd_fail(err, SD_EFAIL, "mirror completion: out of memory");
    }
    for (size_t i = 0; i < vs->n; i++) {
        vec3 l = frame_local(f, vs->p + 3 * i);
        size_t cx = (size_t)(floor(l.x / bin) - c0[0]), cy = (size_t)(floor(l.y / bin) - c0[1]);
        occ[cy * nx + cx] = 1;
        in[vs->index[i]] = 1;
    }
    size_t m = 0;
    for (size_t v = 0; v < tz->nv; v++) {
        if (in[v]) {
            out[m++] = (uint32_t)v;
            continue;
        }
        vec3 l = frame_local(f, tz->v + 3 * v);
        double cx = floor(l.x / bin) - c0[0], cy = floor(-l.y / bin) - c0[1];
        if (!(cx >= 0.0 && cx < span[0] && cy >= 0.0 && cy < span[1]))
            continue;
        if (occ[(size_t)cy * nx + (size_t)cx] && fabs(l.z - parab_height(f, l.x, l.y)) < tol)
            out[m++] = (uint32_t)v;
    }
    free(occ);
    free(in);
    *index = out;
    *n = m;
    return SD_OK;
}
