#include "dilate.h"

#include <math.h>
#include <string.h>

#include "laplace.h"
#include "surf_io.h"

void dilate_defaults(dilate_params *p)
{
    p->thickness = 1.2;
    p->smooth_iterations = 1;
}

sd_status dilate_mesh(mesh *m, const dilate_params *p, dilate_report *rep, sd_error *err)
{
    dilate_report local;
    if (!rep)
        rep = &local;
    memset(rep, 0, sizeof *rep);
    if (!isfinite(p->thickness))
        return sd_fail(err, SD_EUSAGE, "dilate: thickness must be finite");
    if (p->smooth_iterations < 0)
        return sd_fail(err, SD_EUSAGE, "dilate: smooth iterations must be >= 0");
    sd_status s = mesh_compute_normals(m, err);
    if (s)
        return s;
    surf_volume_area(m, &rep->volume_before, &rep->area_before);
    for (size_t i = 0; i < m->nv; i++) {
        const double *n = m->vn + 3 * i;
        if (n[0] == 0 && n[1] == 0 && n[2] == 0) {
            rep->unmoved++;
            continue;
        }
        for (int a = 0; a < 3; a++)
            m->v[3 * i + a] += p->thickness * n[a];
        rep->moved++;
    }
    if (p->smooth_iterations > 0) {
        laplace_params lp;
        laplace_defaults(&lp, LAPLACE_EXPLICIT);
        lp.iterations = p->smooth_iterations;
        if ((s = laplace_smooth(m, NULL, &lp, err)))
            return s;
    }
    if ((s = mesh_compute_normals(m, err)))
        return s;
    surf_volume_area(m, &rep->volume_after, &rep->area_after);
    return SD_OK;
}
