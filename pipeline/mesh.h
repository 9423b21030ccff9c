/* Indexed triangle meshes in millimetres: shared vertices, faces as vertex
 * index triples wound counter-clockwise seen from outside (normals point out
 * of the bone). File I/O: PLY (the pipeline's default, binary little endian
 * with double coordinates) by our own reader and writer, exact; other
 * formats read through assimp; STL and OBJ written by our own writers; all
 * with validation. */
#ifndef SADDLE_MESH_H
#define SADDLE_MESH_H

#include <stddef.h>
#include <stdint.h>
#include "error.h"

typedef struct {
    size_t nv, nf;
    double *v;          /* 3*nv coordinates */
    uint32_t *f;        /* 3*nf vertex indices */
    double *vn;         /* 3*nv unit vertex normals or NULL (mesh_compute_normals) */
    double *fn;         /* 3*nf unit face normals or NULL */
    double *farea;      /* nf face areas or NULL */
} mesh;

/* 1-ring adjacency in compressed rows: the neighbours of vertex i are
 * nbr[start[i] .. start[i+1]-1] (sorted ascending, no repeats); the faces
 * around vertex i are face[fstart[i] .. fstart[i+1]-1]. */
typedef struct {
    size_t nv;
    size_t *start;
    uint32_t *nbr;
    size_t *fstart;
    uint32_t *face;
} mesh_rings;

sd_status mesh_alloc(mesh *m, size_t nv, size_t nf, sd_error *err);
void mesh_free(mesh *m);
sd_status mesh_copy(const mesh *src, mesh *dst, sd_error *err);

/* Face normal eq. 3.3 (unit normal of (v1-v0) x (v2-v0)), face area, and
 * vertex normal eq. 3.4 (normalised mean of the unit normals of the faces
 * around the vertex). Degenerate (zero-area) faces get a zero normal and do
 * not contribute. Allocates vn/fn/farea on first use. */
sd_status mesh_compute_normals(mesh *m, sd_error *err);

sd_status mesh_rings_build(const mesh *m, mesh_rings *r, sd_error *err);
void mesh_rings_free(mesh_rings *r);

/* Validation: indices in range, finite coordinates, no face repeating a
 * vertex. Returns SD_EDATA with "<name>: <what>" (name: file name). */
sd_status mesh_validate(const mesh *m, const char *name, sd_error *err);

/* Topology: every edge in exactly two faces (closed), each directed edge
 * used once (consistently oriented), vertex links are single fans
 * (manifold). Counts connected components and, for a closed manifold,
 * genus = (2*components - V + E - F) / 2 ... per component sum; for an open
 * manifold the boundary loops B are counted too, (2C - V + E - F - B) / 2
 * (a disc has genus 0); -1 when not manifold. V counts referenced vertices. */
typedef struct {
    int closed, oriented, manifold;
    size_t edges, boundary_edges, nonmanifold_edges, nonmanifold_vertices;
    size_t components;
    long genus;                 /* valid when closed and manifold */
    double volume;              /* signed enclosed volume (divergence theorem) */
    double area;
} mesh_topology;
sd_status mesh_topology_check(const mesh *m, mesh_topology *t, sd_error *err);

/* Read a mesh (the extension or content decides). PLY (ascii or binary) is
 * parsed by our own reader: the file's vertex and face order and double
 * coordinates are kept exactly (this assimp is built with float ai_real,
 * and its vertex joining would merge the coincident-but-distinct vertices
 * of the real bone meshes into non-manifold edges). Any other format goes
 * through assimp with no post-processing; loaders that give every face
 * corner its own vertex (STL, OBJ) are welded by exact position and faces
 * this collapses (zero area) are dropped. Faces that are not triangles,
 * points and lines are an error (SD_EDATA); so is a missing file. Meshes
 * of one file are concatenated. The result passes mesh_validate. */
sd_status mesh_read(const char *path, mesh *m, sd_error *err);
/* Parse a mesh held in memory; hint is a file extension such as "ply". */
sd_status mesh_read_memory(const void *data, size_t size, const char *hint, mesh *m, sd_error *err);

/* Write by extension: .ply (binary little endian), .stl (binary), .obj.
 * Atomic. Vertex and face order as in m. Deterministic bytes. */
sd_status mesh_write(const char *path, const mesh *m, sd_error *err);

/* Apply a rigid (or any affine) 4x4 row-major transform to every vertex;
 * normals, if present, are recomputed. A reflection (det < 0) swaps two
 * corners of every face so the mesh stays outward-oriented; a singular or
 * non-affine transform is SD_EDATA. */
sd_status mesh_transform(mesh *m, const double xf[16], sd_error *err);

/* Reduce the face selection keep[nf] (nonzero = selected) to its largest
 * edge-connected patch, by total weight (weight[nf], NULL: face count; ties:
 * the patch with the lowest face index); *components counts the patches. */
sd_status mesh_keep_largest_patch(const mesh *m, unsigned char *keep, const double *weight, size_t *components,
                                  sd_error *err);

/* Compact numbering of the vertices used by the selected faces: map[nv_of_m]
 * gets each used vertex's new index in original order, UINT32_MAX for the
 * others; *nv and *nf count the used vertices and the selected faces. */
void mesh_patch_vertex_map(const mesh *m, const unsigned char *keep, uint32_t *map, size_t *nv, size_t *nf);

#endif
