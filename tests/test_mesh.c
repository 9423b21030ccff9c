/* Meshes: normals (eq. 3.3-3.4) of hand-computed solids, 1-rings, topology
 * (closed, oriented, manifold, components, genus, volume), validation,
 * PLY/STL/OBJ round trips, the PLY parser's edge cases, transforms, and
 * the real bone meshes of ../shared when present. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "mesh.h"

static const double PI = 3.14159265358979323846;

static void make_mesh(mesh *m, const double *v, size_t nv, const uint32_t *f, size_t nf)
{
    sd_error err;
    if (mesh_alloc(m, nv, nf, &err) != SD_OK) {
        fprintf(stderr, "%s\n", err.msg);
        exit(1);
    }
    memcpy(m->v, v, 3 * nv * sizeof *v);
    memcpy(m->f, f, 3 * nf * sizeof *f);
}

/* unit cube; the squares touching vertex 0 and vertex 6 are split along
 * their diagonal through that vertex */
static const double cube_v[] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 1, 1, 1, 0, 1, 1};
static const uint32_t cube_f[] = {
    0, 2, 1, 0, 3, 2,   /* z = 0, normal -z */
    0, 1, 5, 0, 5, 4,   /* y = 0, normal -y */
    0, 4, 7, 0, 7, 3,   /* x = 0, normal -x */
    6, 7, 4, 6, 4, 5,   /* z = 1, normal +z */
    6, 2, 3, 6, 3, 7,   /* y = 1, normal +y */
    6, 5, 1, 6, 1, 2};  /* x = 1, normal +x */

static const double tet_v[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
static const uint32_t tet_f[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};

static const double oct_v[] = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
static const uint32_t oct_f[] = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};

static void check_vec(const double *got, double x, double y, double z, double tol)
{
    CHECK_NEAR(got[0], x, tol);
    CHECK_NEAR(got[1], y, tol);
    CHECK_NEAR(got[2], z, tol);
}

static void test_normals(void)
{
    sd_error err;
    mesh m;
    /* cube */
    make_mesh(&m, cube_v, 8, cube_f, 12);
    CHECK(mesh_compute_normals(&m, &err) == SD_OK);
    static const double want_fn[6][3] = {{0, 0, -1}, {0, -1, 0}, {-1, 0, 0}, {0, 0, 1}, {0, 1, 0}, {1, 0, 0}};
    for (int f = 0; f < 12; f++) {
        check_vec(m.fn + 3 * f, want_fn[f / 2][0], want_fn[f / 2][1], want_fn[f / 2][2], 1e-15);
        CHECK_NEAR(m.farea[f], 0.5, 1e-15);
    }
    double s3 = 1.0 / sqrt(3.0), s6 = 1.0 / sqrt(6.0);
    check_vec(m.vn + 0, -s3, -s3, -s3, 1e-15);          /* two triangles on each of three faces */
    check_vec(m.vn + 18, s3, s3, s3, 1e-15);            /* vertex 6 */
    check_vec(m.vn + 3, 2 * s6, -s6, -s6, 1e-15);       /* vertex 1: x face twice, y and z once */
    mesh_topology t;
    CHECK(mesh_topology_check(&m, &t, &err) == SD_OK);
    CHECK(t.closed && t.oriented && t.manifold && t.components == 1 && t.genus == 0);
    CHECK(t.edges == 18 && t.boundary_edges == 0);
    CHECK_NEAR(t.volume, 1.0, 1e-14);
    CHECK_NEAR(t.area, 6.0, 1e-14);
    mesh_free(&m);

    /* tetrahedron: normals -z, -y, -x and (1,1,1)/sqrt 3 */
    make_mesh(&m, tet_v, 4, tet_f, 4);
    CHECK(mesh_compute_normals(&m, &err) == SD_OK);
    check_vec(m.fn + 0, 0, 0, -1, 1e-15);
    check_vec(m.fn + 3, 0, -1, 0, 1e-15);
    check_vec(m.fn + 6, -1, 0, 0, 1e-15);
    check_vec(m.fn + 9, s3, s3, s3, 1e-15);
    CHECK_NEAR(m.farea[3], sqrt(3.0) / 2.0, 1e-15);
    check_vec(m.vn + 0, -s3, -s3, -s3, 1e-15);
    /* vertex 1: (0,0,-1) + (0,-1,0) + (1,1,1)/sqrt3, normalised */
    double a = s3, b = s3 - 1, len = sqrt(a * a + 2 * b * b);
    check_vec(m.vn + 3, a / len, b / len, b / len, 1e-15);
    mesh_free(&m);

    /* octahedron: faces (+-1,+-1,+-1)/sqrt 3, vertices along the axes */
    make_mesh(&m, oct_v, 6, oct_f, 8);
    CHECK(mesh_compute_normals(&m, &err) == SD_OK);
    check_vec(m.fn + 0, s3, s3, s3, 1e-15);
    check_vec(m.fn + 3 * 6, -s3, -s3, -s3, 1e-15);
    for (int f = 0; f < 8; f++)
        CHECK_NEAR(m.farea[f], sqrt(3.0) / 2.0, 1e-15);
    check_vec(m.vn + 0, 1, 0, 0, 1e-15);
    check_vec(m.vn + 3, -1, 0, 0, 1e-15);
    check_vec(m.vn + 12, 0, 0, 1, 1e-15);
    check_vec(m.vn + 15, 0, 0, -1, 1e-15);
    CHECK(mesh_topology_check(&m, &t, &err) == SD_OK);
    CHECK_NEAR(t.volume, 4.0 / 3.0, 1e-14);
    mesh_free(&m);

    /* a zero-area face (two coincident corners) gets a zero normal and does
     * not tilt the vertex normals */
    static const double dv[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 0, 0};
    static const uint32_t df[] = {0, 1, 2, 1, 3, 2};
    make_mesh(&m, dv, 4, df, 2);
    CHECK(mesh_compute_normals(&m, &err) == SD_OK);
    check_vec(m.fn + 3, 0, 0, 0, 0);
    CHECK(m.farea[1] == 0.0);
    check_vec(m.vn + 3, 0, 0, 1, 1e-15);
    check_vec(m.vn + 9, 0, 0, 0, 0);   /* only on the degenerate face */
    mesh_free(&m);
}

static void test_rings(void)
{
    sd_error err;
    mesh m;
    mesh_rings r;
    make_mesh(&m, oct_v, 6, oct_f, 8);
    CHECK(mesh_rings_build(&m, &r, &err) == SD_OK);
    CHECK(r.nv == 6);
    /* vertex 0 (+x): neighbours +y, -y, +z, -z = 2, 3, 4, 5 */
    CHECK(r.start[1] - r.start[0] == 4);
    for (int q = 0; q < 4; q++)
        CHECK(r.nbr[r.start[0] + q] == (uint32_t)(2 + q));
    /* vertex 4 (+z): 0, 1, 2, 3; faces 0..3 */
    CHECK(r.start[5] - r.start[4] == 4);
    for (int q = 0; q < 4; q++) {
        CHECK(r.nbr[r.start[4] + q] == (uint32_t)q);
        CHECK(r.face[r.fstart[4] + q] == (uint32_t)q);
    }
    for (int v = 0; v < 6; v++)
        CHECK(r.fstart[v + 1] - r.fstart[v] == 4);
    CHECK(r.start[6] == 24 && r.fstart[6] == 24);
    mesh_rings_free(&r);
    mesh_free(&m);

    make_mesh(&m, tet_v, 4, tet_f, 4);
    CHECK(mesh_rings_build(&m, &r, &err) == SD_OK);
    CHECK(r.start[1] - r.start[0] == 3 && r.nbr[0] == 1 && r.nbr[1] == 2 && r.nbr[2] == 3);
    CHECK(r.fstart[4] - r.fstart[3] == 3);
    /* faces around vertex 3: 1, 2, 3 */
    CHECK(r.face[r.fstart[3]] == 1 && r.face[r.fstart[3] + 1] == 2 && r.face[r.fstart[3] + 2] == 3);
    mesh_rings_free(&r);
    mesh_free(&m);
}

/* icosahedron subdivided `level` times, projected to a sphere of radius R */
static void make_icosphere(mesh *out, int level, double R)
{
    double p = (1 + sqrt(5.0)) / 2;
    double v0[] = {-1, p, 0, 1, p, 0, -1, -p, 0, 1, -p, 0, 0, -1, p, 0, 1, p,
                   0, -1, -p, 0, 1, -p, p, 0, -1, p, 0, 1, -p, 0, -1, -p, 0, 1};
    uint32_t f0[] = {0, 11, 5, 0, 5, 1, 0, 1, 7, 0, 7, 10, 0, 10, 11, 1, 5, 9, 5, 11, 4, 11, 10, 2, 10, 7, 6,
                     7, 1, 8, 3, 9, 4, 3, 4, 2, 3, 2, 6, 3, 6, 8, 3, 8, 9, 4, 9, 5, 2, 4, 11, 6, 2, 10, 8, 6, 7,
                     9, 8, 1};
    size_t nv = 12, nf = 20;
    double *v = malloc(3 * nv * sizeof *v);
    uint32_t *f = malloc(3 * nf * sizeof *f);
    memcpy(v, v0, sizeof v0);
    memcpy(f, f0, sizeof f0);
    for (int l = 0; l < level; l++) {
        /* midpoints via a simple edge table (small meshes) */
        size_t ne = 0, cap = 3 * nf;
        uint32_t *ea = malloc(cap * sizeof *ea), *eb = malloc(cap * sizeof *eb), *em = malloc(cap * sizeof *em);
        double *nvv = malloc(3 * (nv + cap) * sizeof *nvv);
        memcpy(nvv, v, 3 * nv * sizeof *v);
        size_t nn = nv;
        uint32_t *nf4 = malloc(12 * nf * sizeof *nf4);
        for (size_t t = 0; t < nf; t++) {
            uint32_t mid[3];
            for (int c = 0; c < 3; c++) {
                uint32_t a = f[3 * t + c], b = f[3 * t + (c + 1) % 3];
                uint32_t lo = a < b ? a : b, hi = a < b ? b : a;
                size_t e;
                for (e = 0; e < ne; e++)
                    if (ea[e] == lo && eb[e] == hi)
                        break;
                if (e == ne) {
                    ea[ne] = lo;
                    eb[ne] = hi;
                    em[ne] = (uint32_t)nn;
                    for (int k = 0; k < 3; k++)
                        nvv[3 * nn + k] = 0.5 * (v[3 * lo + k] + v[3 * hi + k]);
                    nn++;
                    ne++;
                }
                mid[c] = em[e];
            }
            uint32_t a = f[3 * t], b = f[3 * t + 1], c = f[3 * t + 2];
            uint32_t q[12] = {a, mid[0], mid[2], b, mid[1], mid[0], c, mid[2], mid[1], mid[0], mid[1], mid[2]};
            memcpy(nf4 + 12 * t, q, sizeof q);
        }
        free(v);
        free(f);
        free(ea);
        free(eb);
        free(em);
        v = nvv;
        f = nf4;
        nv = nn;
        nf *= 4;
    }
    for (size_t i = 0; i < nv; i++) {
        double l = sqrt(v[3 * i] * v[3 * i] + v[3 * i + 1] * v[3 * i + 1] + v[3 * i + 2] * v[3 * i + 2]);
        for (int k = 0; k < 3; k++)
            v[3 * i + k] *= R / l;
    }
    make_mesh(out, v, nv, f, nf);
    free(v);
    free(f);
}

/* torus: n around the axis, k around the tube */
static void make_torus(mesh *m, int n, int k, double R, double r)
{
    sd_error err;
    mesh_alloc(m, (size_t)n * k, 2 * (size_t)n * k, &err);
    for (int i = 0; i < n; i++)
        for (int j = 0; j < k; j++) {
            double u = 2 * PI * i / n, w = 2 * PI * j / k;
            double *p = m->v + 3 * (size_t)(i * k + j);
            p[0] = (R + r * cos(w)) * cos(u);
            p[1] = (R + r * cos(w)) * sin(u);
            p[2] = r * sin(w);
        }
    size_t t = 0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < k; j++) {
            uint32_t a = (uint32_t)(i * k + j), b = (uint32_t)(((i + 1) % n) * k + j);
            uint32_t c = (uint32_t)(((i + 1) % n) * k + (j + 1) % k), d = (uint32_t)(i * k + (j + 1) % k);
            uint32_t q[6] = {a, b, c, a, c, d};
            memcpy(m->f + 3 * t, q, sizeof q);
            t += 2;
        }
}

static void test_topology(void)
{
    sd_error err;
    mesh m;
    mesh_topology t;

    make_icosphere(&m, 2, 10.0);
    CHECK(m.nv == 162 && m.nf == 320);
    CHECK(mesh_validate(&m, "sphere", &err) == SD_OK);
    CHECK(mesh_topology_check(&m, &t, &err) == SD_OK);
    CHECK(t.closed && t.oriented && t.manifold);
    CHECK(t.edges == 480 && t.components == 1 && t.genus == 0 && t.nonmanifold_vertices == 0);
    CHECK(t.volume > 0.9 * 4.0 / 3.0 * PI * 1000 && t.volume < 4.0 / 3.0 * PI * 1000);
    printf("icosphere level 2: V %zu F %zu E %zu volume %.3f (sphere %.3f)\n", m.nv, m.nf, t.edges, t.volume,
           4.0 / 3.0 * PI * 1000);
    /* flip one face: still closed, no longer oriented */
    uint32_t x = m.f[4];
    m.f[4] = m.f[5];
    m.f[5] = x;
    CHECK(mesh_topology_check(&m, &t, &err) == SD_OK);
    CHECK(t.closed && !t.oriented && t.manifold && t.genus == 0);
    /* remove one face: open with 3 boundary edges, a disc of genus 0 */
    m.nf--;
    CHECK(mesh_topology_check(&m, &t, &err) == SD_OK);
    CHECK(!t.closed && t.boundary_edges == 3 && t.manifold && t.genus == 0);
    mesh_free(&m);

    make_torus(&m, 48, 24, 10.0, 3.0);
    CHECK(mesh_topology_check(&m, &t, &err) == SD_OK);
    CHECK(t.closed && t.oriented && t.manifold && t.components == 1 && t.genus == 1);
    double torus = 2 * PI * PI * 10.0 * 9.0;
    CHECK(t.volume > 0.97 * torus && t.volume < torus);
    printf("torus: genus %ld volume %.3f (analytic %.3f) area %.3f (analytic %.3f)\n", t.genus, t.volume, torus,
           t.area, 4 * PI * PI * 30.0);
    mesh_free(&m);

    /* open patch 3 x 3 squares: 16 vertices, 18 faces, 12 boundary edges */
    double pv[48];
    uint32_t pf[54];
    for (int j = 0; j < 4; j++)
        for (int i = 0; i < 4; i++) {
            pv[3 * (4 * j + i)] = i;
            pv[3 * (4 * j + i) + 1] = j;
            pv[3 * (4 * j + i) + 2] = 0.1 * i * j;
        }
    int q = 0;
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < 3; i++) {
            uint32_t a = (uint32_t)(4 * j + i), b = a + 1, c = a + 5, d = a + 4;
            uint32_t tri[6] = {a, b, c, a, c, d};
            memcpy(pf + 6 * q++, tri, sizeof tri);
        }
    make_mesh(&m, pv, 16, pf, 18);
    CHECK(mesh_topology_check(&m, &t, &err) == SD_OK);
    CHECK(!t.closed && t.oriented && t.manifold && t.boundary_edges == 12 && t.edges == 33);
    CHECK(t.components == 1 && t.genus == 0 && t.nonmanifold_vertices == 0);
    mesh_free(&m);

    /* two tetrahedra sharing vertex 0: non-manifold vertex */
    double tv[21];
    memcpy(tv, tet_v, sizeof tet_v);
    double extra[9] = {-1, 0, 0, 0, -1, 0, 0, 0, -1};
    memcpy(tv + 12, extra, sizeof extra);
    uint32_t tf[24];
    memcpy(tf, tet_f, sizeof tet_f);
    /* the mirrored tetra (0, 4, 5, 6), wound outward */
    uint32_t tf2[12] = {0, 4, 5, 0, 6, 4, 0, 5, 6, 4, 6, 5};
    memcpy(tf + 12, tf2, sizeof tf2);
    make_mesh(&m, tv, 7, tf, 8);
    CHECK(mesh_topology_check(&m, &t, &err) == SD_OK);
    CHECK(t.closed && t.oriented && !t.manifold && t.nonmanifold_vertices == 1 && t.nonmanifold_edges == 0);
    CHECK(t.components == 1 && t.genus == -1);
    CHECK_NEAR(t.volume, 2.0 / 6.0, 1e-15);
    mesh_free(&m);

    /* two separate tetrahedra: two components, genus 0 */
    double sv[24];
    memcpy(sv, tet_v, sizeof tet_v);
    for (int i = 0; i < 12; i++)
        sv[12 + i] = tet_v[i] + (i % 3 == 0 ? 5.0 : 0.0);
    uint32_t sf[24];
    memcpy(sf, tet_f, sizeof tet_f);
    for (int i = 0; i < 12; i++)
        sf[12 + i] = tet_f[i] + 4;
    make_mesh(&m, sv, 8, sf, 8);
    CHECK(mesh_topology_check(&m, &t, &err) == SD_OK);
    CHECK(t.closed && t.manifold && t.components == 2 && t.genus == 0);
    mesh_free(&m);

    /* three triangles on one edge: a non-manifold edge */
    static const double fv[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1};
    static const uint32_t ff[] = {0, 1, 2, 1, 0, 3, 0, 1, 4};
    make_mesh(&m, fv, 5, ff, 3);
    CHECK(mesh_topology_check(&m, &t, &err) == SD_OK);
    CHECK(!t.closed && !t.manifold && !t.oriented && t.nonmanifold_edges == 1 && t.boundary_edges == 6);
    mesh_free(&m);
}

static void test_validate(void)
{
    sd_error err;
    mesh m;
    make_mesh(&m, tet_v, 4, tet_f, 4);
    CHECK(mesh_validate(&m, "tet.ply", &err) == SD_OK);
    m.f[5] = 4;
    CHECK(mesh_validate(&m, "tet.ply", &err) == SD_EDATA);
    CHECK(strstr(err.msg, "tet.ply: ") == err.msg && strstr(err.msg, "out of range"));
    printf("out of range: %s\n", err.msg);
    mesh_topology t;
    CHECK(mesh_topology_check(&m, &t, &err) == SD_EDATA);
    m.f[5] = 3;
    m.v[7] = NAN;
    CHECK(mesh_validate(&m, "tet.ply", &err) == SD_EDATA);
    CHECK(strstr(err.msg, "non-finite") != NULL);
    printf("nan: %s\n", err.msg);
    m.v[7] = INFINITY;
    CHECK(mesh_validate(&m, "tet.ply", &err) == SD_EDATA);
    m.v[7] = 1.0;
    m.f[0] = m.f[1];
    CHECK(mesh_validate(&m, "tet.ply", &err) == SD_EDATA);
    CHECK(strstr(err.msg, "repeats a vertex") != NULL);
    mesh_free(&m);
}

static char tmpdir[4096];

static void tmp_path(char *buf, size_t n, const char *name)
{
    snprintf(buf, n, "%s/%s", tmpdir, name);
}

static int read_file(const char *path, unsigned char **data, size_t *size)
{
    *data = NULL;
    *size = 0;
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return -1;
    fseek(fp, 0, SEEK_END);
    long n = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    *data = malloc((size_t)n + 1);
    *size = fread(*data, 1, (size_t)n, fp);
    fclose(fp);
    return *size == (size_t)n ? 0 : -1;
}

static int write_bytes(const char *path, const void *data, size_t n)
{
    FILE *fp = fopen(path, "wb");
    if (!fp)
        return -1;
    size_t w = fwrite(data, 1, n, fp);
    fclose(fp);
    return w == n ? 0 : -1;
}

/* corner positions of every face agree within tol (relative to 1 + |x|) */
static int same_faces(const mesh *a, const mesh *b, double tol)
{
    if (a->nf != b->nf)
        return 0;
    for (size_t f = 0; f < a->nf; f++)
        for (int c = 0; c < 3; c++)
            for (int k = 0; k < 3; k++) {
                double x = a->v[3 * (size_t)a->f[3 * f + c] + k], y = b->v[3 * (size_t)b->f[3 * f + c] + k];
                if (!(fabs(x - y) <= tol * (1 + fabs(x))))
                    return 0;
            }
    return 1;
}

static void test_io(void)
{
    sd_error err;
    mesh m, r;
    char path[4200], path2[4200];
    make_icosphere(&m, 2, 10.0);
    /* coordinates that float32 cannot hold */
    for (size_t i = 0; i < 3 * m.nv; i++)
        m.v[i] = m.v[i] * (1.0 + 1.0 / 3.0) + 123.456789012345678;

    /* PLY: exact */
    tmp_path(path, sizeof path, "mesh_rt.ply");
    CHECK(mesh_write(path, &m, &err) == SD_OK);
    CHECK(mesh_read(path, &r, &err) == SD_OK);
    CHECK(r.nv == m.nv && r.nf == m.nf);
    CHECK(r.nv == m.nv && memcmp(r.v, m.v, 3 * m.nv * sizeof *m.v) == 0);
    CHECK(r.nf == m.nf && memcmp(r.f, m.f, 3 * m.nf * sizeof *m.f) == 0);
    mesh_free(&r);
    /* deterministic bytes */
    unsigned char *d1 = NULL, *d2 = NULL;
    size_t n1 = 0, n2 = 0;
    tmp_path(path2, sizeof path2, "mesh_rt2.ply");
    CHECK(mesh_write(path2, &m, &err) == SD_OK);
    CHECK(read_file(path, &d1, &n1) == 0 && read_file(path2, &d2, &n2) == 0);
    CHECK(d1 && d2 && n1 == n2 && memcmp(d1, d2, n1) == 0);
    CHECK(d1 && n1 > 200 && memcmp(d1, "ply\nformat binary_little_endian 1.0\n", 36) == 0);
    /* the same bytes through mesh_read_memory */
    CHECK(mesh_read_memory(d1, n1, "ply", &r, &err) == SD_OK);
    CHECK(r.nv == m.nv && memcmp(r.v, m.v, 3 * m.nv * sizeof *m.v) == 0);
    mesh_free(&r);
    /* truncated: one byte short */
    CHECK(mesh_read_memory(d1, n1 - 1, "ply", &r, &err) == SD_EDATA);
    printf("truncated: %s\n", err.msg);
    free(d1);
    free(d2);

    /* STL: float32 */
    tmp_path(path, sizeof path, "mesh_rt.stl");
    CHECK(mesh_write(path, &m, &err) == SD_OK);
    CHECK(mesh_read(path, &r, &err) == SD_OK);
    CHECK(r.nv == m.nv && r.nf == m.nf);
    CHECK(same_faces(&m, &r, 1.2e-7));
    mesh_topology t;
    CHECK(mesh_topology_check(&r, &t, &err) == SD_OK && t.closed && t.oriented && t.genus == 0);
    mesh_free(&r);
    CHECK(read_file(path, &d1, &n1) == 0);
    CHECK(n1 == 84 + 50 * m.nf);
    if (d1) {
        CHECK(mesh_read_memory(d1, n1, "stl", &r, &err) == SD_OK && r.nv == m.nv && same_faces(&m, &r, 1.2e-7));
        mesh_free(&r);
    }
    free(d1);

    /* OBJ: 17 digits in the file; assimp reads float32 */
    tmp_path(path, sizeof path, "mesh_rt.obj");
    CHECK(mesh_write(path, &m, &err) == SD_OK);
    CHECK(mesh_read(path, &r, &err) == SD_OK);
    CHECK(r.nv == m.nv && r.nf == m.nf);
    CHECK(same_faces(&m, &r, 1.2e-7));
    mesh_free(&r);

    /* unknown extension, missing file */
    tmp_path(path, sizeof path, "mesh_rt.xyz");
    CHECK(mesh_write(path, &m, &err) == SD_EUSAGE);
    tmp_path(path, sizeof path, "does-not-exist.ply");
    CHECK(mesh_read(path, &r, &err) == SD_EDATA && strstr(err.msg, path) == err.msg);
    /* invalid meshes are not written */
    m.v[0] = NAN;
    tmp_path(path, sizeof path, "mesh_nan.ply");
    CHECK(mesh_write(path, &m, &err) == SD_EDATA);
    FILE *probe = fopen(path, "rb");
    CHECK(probe == NULL);
    if (probe)
        fclose(probe);
    mesh_free(&m);

    /* PLY variants: ascii with extra properties and elements, CRLF */
    const char *ascii =
        "ply\r\nformat ascii 1.0\r\ncomment a tetrahedron\r\nelement vertex 4\r\nproperty float x\r\n"
        "property float y\r\nproperty float z\r\nproperty uchar red\r\nelement face 4\r\n"
        "property list uchar int vertex_index\r\nproperty float quality\r\nelement edge 1\r\n"
        "property int vertex1\r\nproperty int vertex2\r\nend_header\r\n"
        "0 0 0 255\r\n1 0 0 0\r\n0 1 0 0\r\n0 0 0.1 0\r\n"
        "3 0 2 1 0.5\r\n3 0 1 3 0.5\r\n3 0 3 2 0.5\r\n3 1 2 3 0.5\r\n0 1\r\n";
    CHECK(mesh_read_memory(ascii, strlen(ascii), "ply", &r, &err) == SD_OK);
    CHECK(r.nv == 4 && r.nf == 4 && r.v[11] == 0.1 && r.f[3] == 0 && r.f[4] == 1 && r.f[5] == 3);
    mesh_free(&r);
    /* a quad is refused */
    const char *quad = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                       "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                       "0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
    CHECK(mesh_read_memory(quad, strlen(quad), "ply", &r, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "only triangles") != NULL);
    printf("quad: %s\n", err.msg);
    /* index out of range, negative index, NaN coordinate */
    const char *oor = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                      "0 0 0\n1 0 0\n1 1 0\n3 0 1 3\n";
    CHECK(mesh_read_memory(oor, strlen(oor), "ply", &r, &err) == SD_EDATA && strstr(err.msg, "out of range"));
    const char *neg = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                      "0 0 0\n1 0 0\n1 1 0\n3 0 1 -1\n";
    CHECK(mesh_read_memory(neg, strlen(neg), "ply", &r, &err) == SD_EDATA);
    const char *nan = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                      "0 0 0\n1 nan 0\n1 1 0\n3 0 1 2\n";
    CHECK(mesh_read_memory(nan, strlen(nan), "ply", &r, &err) == SD_EDATA && strstr(err.msg, "non-finite"));
    /* a point cloud is not a mesh; a huge declared count is refused early */
    const char *cloud = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                        "property float z\nend_header\n0 0 0\n";
    CHECK(mesh_read_memory(cloud, strlen(cloud), "ply", &r, &err) == SD_EDATA);
    const char *huge = "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty double x\n"
                       "property double y\nproperty double z\nelement face 0\n"
                       "property list uchar int vertex_indices\nend_header\n";
    CHECK(mesh_read_memory(huge, strlen(huge), "ply", &r, &err) == SD_EDATA && strstr(err.msg, "truncated"));
    /* big endian, short indices in a uint list count */
    unsigned char be[512];
    int hl = snprintf((char *)be, sizeof be,
                      "ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
                      "property double z\nelement face 4\nproperty list uint ushort vertex_indices\nend_header\n");
    size_t bn = (size_t)hl;
    for (int i = 0; i < 12; i++) {
        double x = tet_v[i] * 0.1;
        uint64_t u;
        memcpy(&u, &x, 8);
        for (int b = 7; b >= 0; b--)
            be[bn++] = (unsigned char)(u >> (8 * b));
    }
    for (int f = 0; f < 4; f++) {
        be[bn++] = 0; be[bn++] = 0; be[bn++] = 0; be[bn++] = 3;
        for (int c = 0; c < 3; c++) {
            be[bn++] = 0;
            be[bn++] = (unsigned char)tet_f[3 * f + c];
        }
    }
    CHECK(mesh_read_memory(be, bn, "ply", &r, &err) == SD_OK);
    CHECK(r.nv == 4 && r.nf == 4 && r.v[3] == 0.1 && memcmp(r.f, tet_f, sizeof tet_f) == 0);
    if (r.nv == 4)
        CHECK(mesh_topology_check(&r, &t, &err) == SD_OK && t.closed && t.oriented && t.volume > 0);
    mesh_free(&r);
    /* an STL with points or lines does not exist; an OBJ with a line does */
    const char *objline = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nl 1 2\n";
    CHECK(mesh_read_memory(objline, strlen(objline), "obj", &r, &err) == SD_EDATA);
    printf("obj with a line: %s\n", err.msg);
    const char *objquad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
    CHECK(mesh_read_memory(objquad, strlen(objquad), "obj", &r, &err) == SD_EDATA);
    printf("obj quad: %s\n", err.msg);
    CHECK(mesh_read_memory("garbage", 7, "stl", &r, &err) == SD_EDATA);
    /* a file named .ply that is not PLY */
    tmp_path(path, sizeof path, "not-ply.ply");
    CHECK(write_bytes(path, "hello\n", 6) == 0);
    CHECK(mesh_read(path, &r, &err) == SD_EDATA && strstr(err.msg, "not a PLY file"));
}

static void test_transform(void)
{
    sd_error err;
    mesh m, c;
    make_mesh(&m, tet_v, 4, tet_f, 4);
    CHECK(mesh_compute_normals(&m, &err) == SD_OK);
    CHECK(mesh_copy(&m, &c, &err) == SD_OK);
    CHECK(c.vn && c.fn && c.farea && memcmp(c.vn, m.vn, 12 * sizeof(double)) == 0);
    /* rotation by 90 degrees about z, then translation (1, 2, 3) */
    const double xf[16] = {0, -1, 0, 1, 1, 0, 0, 2, 0, 0, 1, 3, 0, 0, 0, 1};
    CHECK(mesh_transform(&m, xf, &err) == SD_OK);
    check_vec(m.v + 3, 1, 3, 3, 0);   /* (1,0,0) -> (0,1,0) + t */
    check_vec(m.v + 6, 0, 2, 3, 0);   /* (0,1,0) -> (-1,0,0) + t */
    check_vec(m.fn + 3, 1, 0, 0, 1e-15);  /* -y -> +x */
    double s3 = 1.0 / sqrt(3.0);
    check_vec(m.fn + 9, -s3, s3, s3, 1e-15);
    CHECK(memcmp(m.f, tet_f, sizeof tet_f) == 0);
    /* a reflection keeps the outward orientation by swapping corners */
    const double mirror[16] = {-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    CHECK(mesh_transform(&c, mirror, &err) == SD_OK);
    mesh_topology t;
    CHECK(mesh_topology_check(&c, &t, &err) == SD_OK && t.oriented);
    CHECK_NEAR(t.volume, 1.0 / 6.0, 1e-15);
    check_vec(c.fn + 6, 1, 0, 0, 1e-15);
    const double singular[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1};
    CHECK(mesh_transform(&c, singular, &err) == SD_EDATA);
    const double projective[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1};
    CHECK(mesh_transform(&c, projective, &err) == SD_EDATA);
    mesh_free(&m);
    mesh_free(&c);
}

/* The real bones of ../shared (README "Mesh facts"). */
static void test_shared(void)
{
    const char *shared = getenv("SADDLE_SHARED");
    static const struct {
        const char *file;
        size_t nv, nf;
        double volume, area;
        size_t zero_area;
    } bones[] = {{"tz.ply", 2270, 4536, 1256.4, 672.6, 44},
                 {"mc1.ply", 2925, 5846, 3432.6, 1565.5, 102},
                 {"mc2.ply", 4230, 8456, 4450.2, 2102.9, 96},
                 {"mc3.ply", 4113, 8222, 3928.3, 1959.2, 136}};
    char path[4200];
    if (!shared) {
        printf("SADDLE_SHARED not set: real meshes not checked\n");
        return;
    }
    snprintf(path, sizeof path, "%s/data/opensim-hand/tz.ply", shared);
    FILE *probe = fopen(path, "rb");
    if (!probe) {
        printf("%s absent: real meshes not checked\n", path);
        return;
    }
    fclose(probe);
    for (size_t b = 0; b < sizeof bones / sizeof bones[0]; b++) {
        sd_error err;
        mesh m, r;
        mesh_topology t;
        snprintf(path, sizeof path, "%s/data/opensim-hand/%s", shared, bones[b].file);
        CHECK(mesh_read(path, &m, &err) == SD_OK);
        CHECK(m.nv == bones[b].nv && m.nf == bones[b].nf);
        CHECK(mesh_topology_check(&m, &t, &err) == SD_OK);
        CHECK(t.closed && t.oriented && t.manifold && t.components == 1 && t.genus == 0);
        CHECK_NEAR(t.volume, bones[b].volume, 0.05);
        CHECK_NEAR(t.area, bones[b].area, 0.05);
        CHECK(mesh_compute_normals(&m, &err) == SD_OK);
        size_t zero = 0;
        for (size_t f = 0; f < m.nf; f++)
            zero += m.farea[f] == 0.0;
        CHECK(zero == bones[b].zero_area);
        printf("%s: V %zu F %zu closed %d oriented %d genus %ld volume %.2f area %.2f zero-area %zu\n",
               bones[b].file, m.nv, m.nf, t.closed, t.oriented, t.genus, t.volume, t.area, zero);
        /* PLY round trip is exact; STL welds the coincident vertices and
         * drops the zero-area faces but stays closed with the same volume */
        char out[4200];
        tmp_path(out, sizeof out, "bone_rt.ply");
        CHECK(mesh_write(out, &m, &err) == SD_OK && mesh_read(out, &r, &err) == SD_OK);
        CHECK(r.nv == m.nv && r.nf == m.nf && memcmp(r.v, m.v, 3 * m.nv * sizeof(double)) == 0 &&
              memcmp(r.f, m.f, 3 * m.nf * sizeof(uint32_t)) == 0);
        mesh_free(&r);
        tmp_path(out, sizeof out, "bone_rt.stl");
        CHECK(mesh_write(out, &m, &err) == SD_OK && mesh_read(out, &r, &err) == SD_OK);
        CHECK(r.nf == m.nf - zero);
        mesh_topology tr;
        CHECK(mesh_topology_check(&r, &tr, &err) == SD_OK && tr.closed && tr.oriented && tr.manifold &&
              tr.genus == 0);
        CHECK_NEAR(tr.volume, t.volume, 1e-3);
        printf("  as STL: V %zu F %zu closed %d genus %ld volume %.4f\n", r.nv, r.nf, tr.closed, tr.genus,
               tr.volume);
        mesh_free(&r);
        mesh_free(&m);
    }
}

int main(void)
{
    const char *t = getenv("SADDLE_TMP");
    snprintf(tmpdir, sizeof tmpdir, "%s", t ? t : "/tmp");
    test_normals();
    test_rings();
    test_topology();
    test_validate();
    test_io();
    test_transform();
    test_shared();
    return check_done("test_mesh");
}
