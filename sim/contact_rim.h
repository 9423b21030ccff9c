/* How far each vertex of a contact surface lies from the surface's rim
 * (its boundary edges): what the optional rim fade of the contact element
 * weighs by (contact_params.rim_fade, contact.h). A cropped cartilage
 * patch ends where the crop cut it, not where the cartilage ends; an
 * element whose ray slides off that edge while penetrating would drop its
 * whole force at once, a step the integrator cannot cross smoothly. */
#ifndef SADDLE_CONTACT_RIM_H
#define SADDLE_CONTACT_RIM_H

#include "error.h"
#include "mesh.h"

/* dist[i]: the Euclidean distance of vertex i from the nearest boundary
 * edge (an edge of one face), mm; INFINITY on a closed mesh. */
sd_status contact_rim_distance(const mesh *m, const char *name, double *dist, sd_error *err);

/* The weight of a point at distance d from the rim: 0 at the rim, 1 from
 * `fade` inward, the cubic 3x^2 - 2x^3 (x = d / fade) between, so that the
 * force is continuous where a ray leaves the surface. */
static inline double contact_rim_weight(double d, double fade)
{
    double x = d / fade;
    if (!(x > 0))
        return 0;
    return x >= 1 ? 1 : x * x * (3 - 2 * x);
}

#endif
