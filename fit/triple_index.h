/* Point triples for pose clustering (SPEC §4; thesis "matching the detailed
 * against the reference surface"; Hillenbrand 2008): a surface subsampled
 * to points with normals, random point triples whose sides lie in a length
 * band, a rotation-invariant descriptor of each triple (its side lengths and
 * the normals at its corners in the triangle's own frame), and an index of
 * many reference triples by that descriptor, so that for a triple of the
 * detail surface the approximately congruent reference triples are found by
 * one hash look-up instead of a blind search.
 *
 * A triple is stored in canonical corner order: side l[k] is opposite
 * corner k and l[0] >= l[1] >= l[2]. Its frame: origin at the centroid,
 * N = unit((P1 - P0) x (P2 - P0)), u_k = the in-plane unit vector from the
 * centroid towards corner k, w_k = N x u_k. The corner normal n_k has the
 * components e_k = n_k.u_k, f_k = n_k.w_k, d_k = n_k.N, all invariant under
 * rigid motions (not under reflections: a mirror image does not match). */
#ifndef SADDLE_TRIPLE_INDEX_H
#define SADDLE_TRIPLE_INDEX_H

#include <stddef.h>
#include <stdint.h>
#include "error.h"
#include "mesh.h"
#include "pose_rng.h"

/* A surface as points with unit normals, subsampled on a grid of the given
 * spacing (in each occupied cell, the vertex nearest the cell's centre,
 * with the normalised mean normal of the cell's vertices), and for every
 * point the other points at a distance in [side_min, side_max]. */
typedef struct {
    size_t n;
    double *p;              /* 3n */
    double *nrm;            /* 3n unit normals */
    size_t *start;          /* n + 1: band neighbours of i are nbr[start[i] .. start[i+1]-1] */
    uint32_t *nbr;
    double spacing, side_min, side_max;
} tri_set;

/* The subsampling alone: *p and *n (3 per point, malloc'ed) and *count. */
sd_status tri_subsample(const mesh *m, double spacing, double **p, double **n, size_t *count, sd_error *err);

/* m needs vertex normals (mesh_compute_normals). A vertex without a normal
 * (isolated) is skipped. */
sd_status tri_set_build(tri_set *s, const mesh *m, double spacing, double side_min, double side_max,
                        sd_error *err);
void tri_set_free(tri_set *s);

typedef struct {
    uint32_t v[3];          /* canonical corner order */
    float l[3];             /* sides, l[k] opposite corner k, descending */
    float e[3], f[3], d[3]; /* corner normals in the triangle frame */
} tri_triple;

/* Shape limits and tolerances of the descriptor. */
typedef struct {
    double min_height;      /* least height of the triangle / its longest side [0.3] */
    double side_bin;        /* bin width of a side length, mm */
    double normal_bin;      /* bin width of e_k */
    double side_tol;        /* a candidate's sides differ by at most this, mm */
    double normal_tol;      /* ... and each normal component by at most this */
} tri_params;

/* m attempts at a random triple of s: corner 0 uniform, corners 1 and 2
 * among its band neighbours (up to 6 tries for corner 2) with the third
 * side in the band and a height of at least min_height times the longest
 * side. The random neighbour look-ups of all m attempts are issued before
 * any is used (prefetching hides their cache misses). The triples found go
 * to out[0 .. r-1]; returns r <= m (0 for a sparse or tiny set). */
size_t tri_sample_batch(const tri_set *s, const tri_params *p, pose_rng *rng, size_t m, tri_triple *out);

/* The descriptor of corners a, b, c of s in canonical order (permuting
 * them); 0 if the triangle is degenerate. */
int tri_describe(const tri_set *s, uint32_t a, uint32_t b, uint32_t c, tri_triple *t);

/* The index: reference triples hashed by their bin in (l_k, e_k, f_k),
 * k = 0..2 (widths side_bin and normal_bin; an open-addressing table from
 * bin to a run of the triples sorted by bin). Every triple is also stored
 * under each corner order that is canonical within side_tol
 * (near-isosceles triangles), so the query's canonical order is always
 * among them. A candidate of the query's bin must still be within the
 * tolerances in every component (tri_key_compatible).
 *
 * A stored triple: its corners and its descriptor, compact (32 bytes) so
 * that a bin is scanned from a few consecutive cache lines: sides in 1/256
 * mm, normal components in 1/127. */
typedef struct {
    uint32_t v[3];
    uint16_t l[3];
    int8_t e[3], f[3], d[3];
    uint8_t pad[5];
} tri_key;

typedef struct {
    tri_params par;
    size_t n;               /* stored triples (with the extra orders) */
    tri_key *key;           /* sorted by bin */
    int side_tol_q, normal_tol_q;   /* tolerances in key units */
    size_t nslots;          /* power of two */
    struct tri_slot {
        uint64_t code;      /* bin code, UINT64_MAX empty */
        uint32_t start;     /* first triple of the bin */
        uint32_t count;
    } *slot;
    size_t bins;            /* occupied bins */
    double side_min;
} tri_index;

/* Index `count` random triples of s (tri_sample_batch) drawn from their own
 * stream of the seed. */
sd_status tri_index_build(tri_index *ix, const tri_set *s, const tri_params *p, size_t count, uint64_t seed,
                          sd_error *err);
void tri_index_free(tri_index *ix);

/* The query's key. */
void tri_key_make(const tri_triple *t, tri_key *k);

/* The stored triples in a query's bin, in steps so that a caller can
 * prefetch between them: the bin code, its first slot (prefetch
 * &ix->slot[slot]) and the probe from there, which returns the count and
 * sets *first: key[*first .. *first + count - 1]. */
uint64_t tri_index_code(const tri_index *ix, const tri_triple *q);
size_t tri_index_first_slot(const tri_index *ix, uint64_t code);
size_t tri_index_probe(const tri_index *ix, uint64_t code, size_t slot, size_t *first);

#if defined(__GNUC__)
#define TRI_PREFETCH(p) __builtin_prefetch(p)
#else
#define TRI_PREFETCH(p) ((void)(p))
#endif

/* Key b within the index's tolerances of the query key a. */
static inline int tri_key_compatible(const tri_index *ix, const tri_key *a, const tri_key *b)
{
    int st = ix->side_tol_q, nt = ix->normal_tol_q;
    for (int k = 0; k < 3; k++) {
        int dl = (int)a->l[k] - (int)b->l[k];
        int de = (int)a->e[k] - (int)b->e[k], df = (int)a->f[k] - (int)b->f[k], dd = (int)a->d[k] - (int)b->d[k];
        if (dl > st || dl < -st || de > nt || de < -nt || df > nt || df < -nt || dd > nt || dd < -nt)
            return 0;
    }
    return 1;
}

#endif
