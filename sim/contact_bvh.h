/* Axis-aligned bounding-box tree over the triangles of one surface, built
 * once in the surface's body frame (SPEC §6.1): binned surface-area
 * heuristic, nodes flattened depth first into one array, traversed without
 * recursion. Ray queries give the nearest triangle hit by a segment
 * (Moller-Trumbore in double precision). Boxes are float, relative to
 * where the segment enters the tree's box and padded outward, so rounding
 * never culls a hit. The hot loop of the contact element. */
#ifndef SADDLE_CONTACT_BVH_H
#define SADDLE_CONTACT_BVH_H

#include <stddef.h>
#include <stdint.h>

#include "error.h"
#include "mesh.h"

/* An inner node holds the boxes of its two children (one 64-byte line):
 * child[i] >= 0 is an inner node, child[i] < 0 a leaf, ~child[i] =
 * 16 * first + count over the leaf-ordered triangles (count <= 15). */
typedef struct {
    float lo[2][3], hi[2][3];
    int32_t child[2];
    int32_t pad_[2];
} bvh_node;

typedef struct {
    size_t nnodes, ntris;
    bvh_node *node;     /* inner nodes; node[0] is the root when root >= 0 */
    int32_t root;       /* the root reference (an inner node or a leaf, as child[]) */
    double lo[3], hi[3];/* box of the whole tree (exact, double) */
    double pad;         /* outward padding of the float boxes, mm */
    double *tri;        /* 9 per triangle in leaf order: v0, e1 = v1 - v0, e2 = v2 - v0 */
    double *tri_h;      /* 4 per triangle: its heights over the edges opposite v0, v1, v2, and 1/(2 area) */
    uint32_t *face;     /* mesh face of each leaf-ordered triangle */
    int depth;          /* levels of inner nodes */
} contact_bvh;

/* Moller-Trumbore: does o + t d meet the triangle tri = (v0, e1, e2) at
 * some t > 0? Edges and vertices count (barycentric tolerance 1e-9). */
static inline int contact_tri_hit(const double *tri, const double o[3], const double d[3], double *t_out)
{
    const double eps = 1e-9;
    const double *e1 = tri + 3, *e2 = tri + 6;
    double p[3] = {d[1] * e2[2] - d[2] * e2[1], d[2] * e2[0] - d[0] * e2[2], d[0] * e2[1] - d[1] * e2[0]};
    double det = e1[0] * p[0] + e1[1] * p[1] + e1[2] * p[2];
    if (det == 0)
        return 0;   /* the ray is parallel to the triangle's plane */
    /* barycentric tests scaled by |det|: one division, for the hit only */
    double sg = det > 0 ? 1 : -1, ad = sg * det, lo = -eps * ad, hi = (1 + eps) * ad;
    double s[3] = {o[0] - tri[0], o[1] - tri[1], o[2] - tri[2]};
    double u = sg * (s[0] * p[0] + s[1] * p[1] + s[2] * p[2]);
    if (u < lo || u > hi)
        return 0;
    double q[3] = {s[1] * e1[2] - s[2] * e1[1], s[2] * e1[0] - s[0] * e1[2], s[0] * e1[1] - s[1] * e1[0]};
    double v = sg * (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]);
    if (v < lo || u + v > hi)
        return 0;
    double tt = (e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2]) / det;
    *t_out = tt;
    return tt > 0;
}

/* Nearest hit with 0 < t <= *best among the n leaf-order triangles of
 * list (ties, as on a shared edge, go to the lower face index). */
static inline void contact_tri_list(const contact_bvh *b, const uint32_t *list, int n, const double o[3],
                                    const double d[3], double *best, long *hit)
{
    for (int i = 0; i < n; i++) {
        double tt;
        if (contact_tri_hit(b->tri + 9 * (size_t)list[i], o, d, &tt) && tt <= *best) {
            long f = (long)b->face[list[i]];
            if (tt < *best || *hit < 0 || f < *hit) {
                *best = tt;
                *hit = f;
            }
        }
    }
}

/* Build over the faces of m with nonzero area (degenerate faces cannot be
 * hit and are left out). An empty tree (no such face) is valid and never
 * hit. name is used in messages. */
sd_status contact_bvh_build(const mesh *m, const char *name, contact_bvh *b, sd_error *err);
void contact_bvh_free(contact_bvh *b);

/* The nearest triangle that the segment o + t d, 0 < t <= tmax, meets
 * (d need not be unit; t is in its units). Edges and vertices count as
 * hits (a relative tolerance of 1e-9 in barycentric coordinates), so a
 * ray through a shared edge is never lost between two triangles. Returns
 * the mesh face index and sets *t_hit, or returns -1. */
long contact_bvh_ray(const contact_bvh *b, const double o[3], const double d[3], double tmax, double *t_hit);

/* Every triangle that may come within distance r of the segment o + t d,
 * 0 <= t <= tmax, |d| = 1: up to max leaf-order triangle indices into out;
 * returns their number, or -1 if there are more than max. Conservative: a
 * triangle is left out only when a lower bound of its distance is >= r
 * (the height of the segment's ends over its plane when the segment does
 * not cross it; else, where the line crosses the plane at angle theta, the
 * distance from that point to the nearest edge line outside times
 * sin theta), so every triangle the segment meets is among them. */
int contact_bvh_near(const contact_bvh *b, const double o[3], const double d[3], double tmax, double r, uint32_t *out,
                     int max);

/* contact_bvh_ray restricted to the n leaf-order triangles of list: the
 * same answer as contact_bvh_ray whenever list holds every triangle the
 * segment meets. */
long contact_bvh_ray_list(const contact_bvh *b, const uint32_t *list, int n, const double o[3], const double d[3],
                          double tmax, double *t_hit);

#endif
