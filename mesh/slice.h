/* Slice overlay (SPEC §3 step 10, thesis Fig. 3.12): the contour of
 * surfaces in an index plane of an image, drawn over that image slice.
 *
 * The plane is {index[axis] = index} of the volume (through the centres of
 * that slice's voxels). Surfaces (mm) are mapped to continuous voxel indices
 * through the inverse affine, so oblique and anisotropic images work; each
 * triangle with vertices on both sides of the plane gives one segment
 * between its two edge crossings (thesis §3.2.1; a vertex exactly on the
 * plane counts as above it, so every crossing is found once).
 *
 * Picture: the in-plane axes are (i, j) for axis k, (i, k) for axis j and
 * (j, k) for axis i; the first runs left to right, the second bottom to top.
 * Pixels are square in millimetres: `scale` pixels per voxel along the
 * finer in-plane axis, proportionally more along the coarser one. Label
 * volumes are drawn as grey levels (0 black, labels 80..200 by value),
 * float volumes by their range in the volume (min black, max white).
 * Contours are anti-aliased lines of `line_width` pixels. */
#ifndef SADDLE_SLICE_H
#define SADDLE_SLICE_H

#include <stddef.h>
#include "error.h"
#include "mesh.h"
#include "volume.h"

typedef struct {
    int axis;               /* 0 = i, 1 = j, 2 = k */
    long index;             /* slice index along axis */
    double scale;           /* pixels per (finer in-plane) voxel, default 4 */
    double line_width;      /* pixels, default max(1.5, scale / 2) when <= 0 */
} slice_params;

typedef struct {
    const mesh *m;
    unsigned char rgb[3];
} slice_surface;

typedef struct {
    size_t width, height;
    size_t segments[16];    /* contour segments per surface (first 16) */
    size_t segments_total;
} slice_report;

/* One segment list of the plane-surface intersection, in continuous voxel
 * index coordinates of the two in-plane axes: seg[4*s..4*s+3] = u0 w0 u1 w1.
 * *seg is malloc'd (NULL when there is none). */
sd_status slice_intersect(const volume *img, const mesh *m, int axis, double index, double **seg, size_t *nseg,
                          sd_error *err);

/* Render into an RGB buffer (*rgb, 3*width*height bytes, malloc'd). */
sd_status slice_render(const volume *img, const slice_params *p, const slice_surface *s, size_t ns,
                       unsigned char **rgb, slice_report *rep, sd_error *err);

/* Write 8-bit RGB PNG atomically (deterministic bytes: no time chunk). */
sd_status slice_write_png(const char *path, const unsigned char *rgb, size_t width, size_t height, sd_error *err);

/* The slice index along `axis` whose plane passes nearest to the point p
 * (mm): p through the inverse affine, rounded. SD_EDATA if that index lies
 * outside the image. */
sd_status slice_index_through(const volume *img, int axis, const double p[3], long *index, sd_error *err);

/* Area-weighted centroid of a surface's triangles (mm); SD_EDATA if the
 * surface has no area. */
sd_status slice_surface_centroid(const mesh *m, double c[3], sd_error *err);

/* Colour: a name (red, blue, green, yellow, cyan, magenta, orange, white,
 * black) or #rrggbb. Returns 0 on success. */
int slice_parse_colour(const char *s, unsigned char rgb[3]);

#endif
