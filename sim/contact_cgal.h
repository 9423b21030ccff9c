/* The contact element's ray queries done by CGAL's AABB_tree (exact
 * predicates): the reference implementation that the hand-written tree of
 * contact_bvh.h is tested against, face by face. Not used in the hot loop. */
#ifndef SADDLE_CONTACT_CGAL_H
#define SADDLE_CONTACT_CGAL_H

#ifdef __cplusplus
extern "C" {
#endif

#include "error.h"
#include "mesh.h"

typedef struct contact_cgal contact_cgal;

/* A CGAL AABB tree over the faces of m with nonzero area (m not kept). */
sd_status contact_cgal_new(const mesh *m, const char *name, contact_cgal **out, sd_error *err);
void contact_cgal_free(contact_cgal *c);

/* As contact_bvh_ray: the nearest face met by o + t d, 0 < t <= tmax
 * (every intersection of the segment, exactly decided, then the smallest
 * t); -1 if none. */
long contact_cgal_ray(const contact_cgal *c, const double o[3], const double d[3], double tmax, double *t_hit);

#ifdef __cplusplus
}
#endif

#endif
