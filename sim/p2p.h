/* Geometry of a point-to-point force element (muscle string or ligament
 * string, SPEC §6.2-6.3): the proximal attachment fixed in the TZ frame,
 * the distal one in the MC1 frame; the force on MC1 acts at the distal
 * point along the line towards the proximal point. */
#ifndef SADDLE_P2P_H
#define SADDLE_P2P_H

#include "geom.h"

typedef struct {
    vec3 prox, dist;        /* attachments, TZ frame, mm */
    vec3 unit;              /* distal -> proximal, unit (0 if they coincide) */
    double r;               /* attachment distance, mm */
} p2p_line;

/* pose: MC1 frame -> TZ frame. */
p2p_line p2p_geometry(const double prox_tz[3], const double dist_mc1[3], xform pose);

/* dr/dt for MC1 moving with velocity v of its origin (TZ frame) and
 * angular velocity w (MC1 frame), TZ fixed. */
double p2p_rate(const p2p_line *g, xform pose, vec3 v, vec3 w);

/* Tension F >= 0 as force on MC1 (at the distal point, towards the
 * proximal one) and its moment about the MC1 frame origin, TZ frame. */
void p2p_load(const p2p_line *g, xform pose, double F, vec3 *force, vec3 *moment);

#endif
