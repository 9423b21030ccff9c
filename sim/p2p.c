#include "p2p.h"

p2p_line p2p_geometry(const double prox_tz[3], const double dist_mc1[3], xform pose)
{
    p2p_line g;
    g.prox = vec3_make(prox_tz[0], prox_tz[1], prox_tz[2]);
    g.dist = xform_point(pose, vec3_make(dist_mc1[0], dist_mc1[1], dist_mc1[2]));
    vec3 d = vec3_sub(g.prox, g.dist);
    g.r = vec3_norm(d);
    g.unit = g.r > 0 ? vec3_scale(d, 1 / g.r) : vec3_make(0, 0, 0);
    return g;
}

double p2p_rate(const p2p_line *g, xform pose, vec3 v, vec3 w)
{
    vec3 wt = xform_vector(pose, w);
    vec3 vd = vec3_add(v, vec3_cross(wt, vec3_sub(g->dist, xform_trans(pose))));  /* velocity of the distal point */
    return -vec3_dot(g->unit, vd);
}

void p2p_load(const p2p_line *g, xform pose, double F, vec3 *force, vec3 *moment)
{
    *force = vec3_scale(g->unit, F);                                    /* eq. 3.53, 3.62 */
    *moment = vec3_cross(vec3_sub(g->dist, xform_trans(pose)), *force);
}
