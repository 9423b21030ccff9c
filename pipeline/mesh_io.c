/* Mesh file I/O.
 *
 * Reading. PLY (ascii, binary little and big endian) is parsed here, not by
 * assimp: this assimp is built with single-precision ai_real, so its PLY
 * loader rounds double coordinates to float32, and its vertex-joining step
 * merges vertices that coincide but are distinct in the file (the real
 * bone meshes have such pairs on zero-length edges; joining them makes
 * faces repeat a vertex and edges non-manifold). Our parser keeps the
 * file's vertex and face order and every bit of double coordinates. Every
 * other format goes through assimp (aiImportFile / aiImportFileFromMemory)
 * with no post-processing at all; node transforms are applied, meshes are
 * concatenated with index offsets, non-triangle faces, points and lines
 * are errors. Loaders that give every face corner its own vertex (STL,
 * OBJ) are welded here by exact position (assimp's JoinIdenticalVertices
 * would not weld STL, whose per-face normals differ); faces that this
 * collapses (two corners at one position, zero area) are dropped.
 *
 * Writing is our own and deterministic: PLY binary little endian with
 * double x, y, z and "list uchar int vertex_indices"; STL binary (float32,
 * face normals from the double data, attribute 0); OBJ with 17
 * significant digits. All through atomic.h. */
#include "mesh.h"

#include <assimp/cimport.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "atomic.h"

/* ------------------------------------------------------------------ */
/* PLY reader                                                           */

typedef enum { PT_NONE, PT_I8, PT_U8, PT_I16, PT_U16, PT_I32, PT_U32, PT_F32, PT_F64 } ply_type;

typedef struct {
    char name[64];
    ply_type type;          /* scalar type, or list item type */
    ply_type count_type;    /* list count type; PT_NONE for a scalar */
} ply_prop;

typedef struct {
    char name[64];
    uint64_t count;
    ply_prop *props;
    size_t nprops, cap;
} ply_element;

enum { PLY_ASCII, PLY_LE, PLY_BE };

#define PLY_MAX_ELEMENTS 256
#define PLY_MAX_PROPS 256

typedef struct {
    const unsigned char *p, *end;
    int format;
    const char *name;
    sd_error *err;
} ply_reader;

static int type_size(ply_type t)
{
    switch (t) {
    case PT_I8: case PT_U8: return 1;
    case PT_I16: case PT_U16: return 2;
    case PT_I32: case PT_U32: case PT_F32: return 4;
    case PT_F64: return 8;
    default: return 0;
    }
}

static int type_is_int(ply_type t) { return t != PT_NONE && t != PT_F32 && t != PT_F64; }

static ply_type parse_type(const char *s)
{
    static const struct { const char *name; ply_type t; } names[] = {
        {"char", PT_I8}, {"int8", PT_I8}, {"uchar", PT_U8}, {"uint8", PT_U8},
        {"short", PT_I16}, {"int16", PT_I16}, {"ushort", PT_U16}, {"uint16", PT_U16},
        {"int", PT_I32}, {"int32", PT_I32}, {"uint", PT_U32}, {"uint32", PT_U32},
        {"float", PT_F32}, {"float32", PT_F32}, {"double", PT_F64}, {"float64", PT_F64}};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++)
        if (strcmp(s, names[i].name) == 0)
            return names[i].t;
    return PT_NONE;
}

/* Split a header line (no terminator) into at most 8 words. */
static int split_words(const char *line, size_t len, char words[8][64], int *n)
{
    *n = 0;
    size_t i = 0;
    while (i < len) {
        while (i < len && (line[i] == ' ' || line[i] == '\t'))
            i++;
        if (i >= len)
            break;
        size_t j = i;
        while (j < len && line[j] != ' ' && line[j] != '\t')
            j++;
        if (*n >= 8 || j - i >= 64)
            return -1;
        memcpy(words[*n], line + i, j - i);
        words[*n][j - i] = '\0';
        (*n)++;
        i = j;
    }
    return 0;
}

static void free_elements(ply_element *el, size_t n)
{
    for (size_t i = 0; i < n; i++)
        free(el[i].props);
    free(el);
}

/* Parse the header; on success *body points after "end_header\n". */
static sd_status ply_header(const unsigned char *data, size_t size, const char *name, int *format,
                            ply_element **elements, size_t *nelements, const unsigned char **body, sd_error *err)
{
    const char *p = (const char *)data, *end = p + size;
    ply_element *el = NULL;
    size_t nel = 0;
    int have_format = 0, lineno = 0;
    *elements = NULL;
    *nelements = 0;
    for (;;) {
        const char *nl = memchr(p, '\n', (size_t)(end - p));
        if (!nl) {
            free_elements(el, nel);
            return sd_fail(err, SD_EDATA, "%s: PLY header has no end_header line", name);
        }
        size_t len = (size_t)(nl - p);
        if (len && p[len - 1] == '\r')
            len--;
        if (memchr(p, '\0', len)) {
            free_elements(el, nel);
            return sd_fail(err, SD_EDATA, "%s: PLY header contains a NUL byte", name);
        }
        lineno++;
        char w[8][64];
        int nw = 0;
        int is_comment = lineno > 1 && len >= 7 && (memcmp(p, "comment", 7) == 0 || (len >= 8 && memcmp(p, "obj_info", 8) == 0));
        if (!is_comment && split_words(p, len, w, &nw) != 0) {
            free_elements(el, nel);
            return sd_fail(err, SD_EDATA, "%s: PLY header line %d is malformed", name, lineno);
        }
        const char *next = nl + 1;
        if (lineno == 1) {
            if (!(nw == 1 && strcmp(w[0], "ply") == 0)) {
                free_elements(el, nel);
                return sd_fail(err, SD_EDATA, "%s: not a PLY file", name);
            }
        } else if (is_comment || nw == 0) {
            /* skip */
        } else if (strcmp(w[0], "format") == 0) {
            if (nw != 3 || have_format || strcmp(w[2], "1.0") != 0) {
                free_elements(el, nel);
                return sd_fail(err, SD_EDATA, "%s: PLY header line %d: bad format line", name, lineno);
            }
            if (strcmp(w[1], "ascii") == 0)
                *format = PLY_ASCII;
            else if (strcmp(w[1], "binary_little_endian") == 0)
                *format = PLY_LE;
            else if (strcmp(w[1], "binary_big_endian") == 0)
                *format = PLY_BE;
            else {
                free_elements(el, nel);
                return sd_fail(err, SD_EDATA, "%s: PLY format \"%s\" unknown", name, w[1]);
            }
            have_format = 1;
        } else if (strcmp(w[0], "element") == 0) {
            char *e;
            if (nw != 3 || w[2][0] == '-' || !isdigit((unsigned char)w[2][0])) {
                free_elements(el, nel);
                return sd_fail(err, SD_EDATA, "%s: PLY header line %d: bad element line", name, lineno);
            }
            errno = 0;
            unsigned long long c = strtoull(w[2], &e, 10);
            if (*e != '\0' || errno == ERANGE || nel >= PLY_MAX_ELEMENTS) {
                free_elements(el, nel);
                return sd_fail(err, SD_EDATA, "%s: PLY header line %d: bad element line", name, lineno);
            }
            ply_element *grown = realloc(el, (nel + 1) * sizeof *el);
            if (!grown) {
                free_elements(el, nel);
                return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
            }
            el = grown;
            memset(&el[nel], 0, sizeof el[nel]);
            strcpy(el[nel].name, w[1]);
            el[nel].count = c;
            nel++;
        } else if (strcmp(w[0], "property") == 0) {
            ply_prop pr;
            memset(&pr, 0, sizeof pr);
            int ok = nel > 0;
            if (ok && nw == 3) {
                pr.type = parse_type(w[1]);
                strcpy(pr.name, w[2]);
                ok = pr.type != PT_NONE;
            } else if (ok && nw == 5 && strcmp(w[1], "list") == 0) {
                pr.count_type = parse_type(w[2]);
                pr.type = parse_type(w[3]);
                strcpy(pr.name, w[4]);
                ok = type_is_int(pr.count_type) && pr.type != PT_NONE;
            } else {
                ok = 0;
            }
            ply_element *cur = ok ? &el[nel - 1] : NULL; /* ok implies an element exists */
            if (ok && cur->nprops >= PLY_MAX_PROPS)
                ok = 0;
            if (!ok) {
                free_elements(el, nel);
                return sd_fail(err, SD_EDATA, "%s: PLY header line %d: bad property line", name, lineno);
            }
            if (cur->nprops == cur->cap) {
                size_t cap = cur->cap ? 2 * cur->cap : 4;
                ply_prop *g = realloc(cur->props, cap * sizeof *g);
                if (!g) {
                    free_elements(el, nel);
                    return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
                }
                cur->props = g;
                cur->cap = cap;
            }
            cur->props[cur->nprops++] = pr;
        } else if (strcmp(w[0], "end_header") == 0 && nw == 1) {
            if (!have_format) {
                free_elements(el, nel);
                return sd_fail(err, SD_EDATA, "%s: PLY header has no format line", name);
            }
            *elements = el;
            *nelements = nel;
            *body = (const unsigned char *)next;
            return SD_OK;
        } else {
            free_elements(el, nel);
            return sd_fail(err, SD_EDATA, "%s: PLY header line %d: unknown keyword \"%s\"", name, lineno, w[0]);
        }
        p = next;
    }
}

/* Read one value; integers exactly into *iv (and *dv), floats into *dv. */
static int ply_value(ply_reader *r, ply_type t, int64_t *iv, double *dv)
{
    if (r->format == PLY_ASCII) {
        while (r->p < r->end && isspace(*r->p))
            r->p++;
        const unsigned char *s = r->p;
        while (r->p < r->end && !isspace(*r->p))
            r->p++;
        size_t len = (size_t)(r->p - s);
        if (len == 0) {
            sd_fail(r->err, SD_EDATA, "%s: PLY data truncated", r->name);
            return -1;
        }
        char tok[72];
        if (len >= sizeof tok) {
            sd_fail(r->err, SD_EDATA, "%s: PLY value too long", r->name);
            return -1;
        }
        memcpy(tok, s, len);
        tok[len] = '\0';
        char *e;
        errno = 0;
        if (type_is_int(t)) {
            long long x = strtoll(tok, &e, 10);
            if (*e != '\0' || errno == ERANGE) {
                sd_fail(r->err, SD_EDATA, "%s: PLY value \"%s\" is not an integer", r->name, tok);
                return -1;
            }
            static const long long lo[] = {0, -128, 0, -32768, 0, -2147483647LL - 1, 0};
            static const long long hi[] = {0, 127, 255, 32767, 65535, 2147483647LL, 4294967295LL};
            if (x < lo[t] || x > hi[t]) {
                sd_fail(r->err, SD_EDATA, "%s: PLY value %s out of range for its type", r->name, tok);
                return -1;
            }
            *iv = x;
            *dv = (double)x;
        } else {
            double x = strtod(tok, &e);
            if (*e != '\0' || e == tok) {
                sd_fail(r->err, SD_EDATA, "%s: PLY value \"%s\" is not a number", r->name, tok);
                return -1;
            }
            *dv = x;
            *iv = 0;
        }
        return 0;
    }
    int n = type_size(t);
    if (r->end - r->p < n) {
        sd_fail(r->err, SD_EDATA, "%s: PLY data truncated", r->name);
        return -1;
    }
    uint64_t u = 0;
    for (int i = 0; i < n; i++) {
        int k = r->format == PLY_LE ? i : n - 1 - i;
        u |= (uint64_t)r->p[k] << (8 * i);
    }
    r->p += n;
    switch (t) {
    case PT_I8: *iv = (int8_t)(uint8_t)u; break;
    case PT_U8: *iv = (uint8_t)u; break;
    case PT_I16: *iv = (int16_t)(uint16_t)u; break;
    case PT_U16: *iv = (uint16_t)u; break;
    case PT_I32: *iv = (int32_t)(uint32_t)u; break;
    case PT_U32: *iv = (uint32_t)u; break;
    case PT_F32: {
        uint32_t b = (uint32_t)u;
        float f;
        memcpy(&f, &b, sizeof f);
        *dv = f;
        *iv = 0;
        return 0;
    }
    case PT_F64: {
        double d;
        memcpy(&d, &u, sizeof d);
        *dv = d;
        *iv = 0;
        return 0;
    }
    default:
        return -1;
    }
    *dv = (double)*iv;
    return 0;
}

/* Minimal bytes of one element instance (lists counted as empty). */
static size_t element_min_size(const ply_element *e, int format)
{
    size_t s = 0;
    for (size_t i = 0; i < e->nprops; i++) {
        const ply_prop *p = &e->props[i];
        if (format == PLY_ASCII)
            s += 1;
        else
            s += (size_t)type_size(p->count_type != PT_NONE ? p->count_type : p->type);
    }
    return s;
}

static int element_has_list(const ply_element *e)
{
    for (size_t i = 0; i < e->nprops; i++)
        if (e->props[i].count_type != PT_NONE)
            return 1;
    return 0;
}

static sd_status ply_parse(const unsigned char *data, size_t size, const char *name, mesh *m, sd_error *err)
{
    int format = PLY_ASCII;
    ply_element *el;
    size_t nel;
    const unsigned char *body;
    memset(m, 0, sizeof *m);
    sd_status s = ply_header(data, size, name, &format, &el, &nel, &body, err);
    if (s)
        return s;

    /* locate the vertex and face elements and their properties */
    long ve = -1, fe = -1;
    int px = -1, py = -1, pz = -1, pf = -1;
    for (size_t i = 0; i < nel; i++) {
        if (strcmp(el[i].name, "vertex") == 0) {
            if (ve >= 0) {
                s = sd_fail(err, SD_EDATA, "%s: PLY has two vertex elements", name);
                goto out;
            }
            ve = (long)i;
            for (size_t k = 0; k < el[i].nprops; k++) {
                const ply_prop *p = &el[i].props[k];
                int *slot = strcmp(p->name, "x") == 0 ? &px : strcmp(p->name, "y") == 0 ? &py
                          : strcmp(p->name, "z") == 0 ? &pz : NULL;
                if (!slot)
                    continue;
                if (*slot >= 0 || p->count_type != PT_NONE) {
                    s = sd_fail(err, SD_EDATA, "%s: PLY vertex property %s is repeated or a list", name, p->name);
                    goto out;
                }
                *slot = (int)k;
            }
        } else if (strcmp(el[i].name, "face") == 0) {
            if (fe >= 0) {
                s = sd_fail(err, SD_EDATA, "%s: PLY has two face elements", name);
                goto out;
            }
            fe = (long)i;
            for (size_t k = 0; k < el[i].nprops; k++) {
                const ply_prop *p = &el[i].props[k];
                if (strcmp(p->name, "vertex_indices") != 0 && strcmp(p->name, "vertex_index") != 0)
                    continue;
                if (pf >= 0 || p->count_type == PT_NONE || !type_is_int(p->type)) {
                    s = sd_fail(err, SD_EDATA, "%s: PLY face property %s is repeated or not an integer list", name,
                                p->name);
                    goto out;
                }
                pf = (int)k;
            }
        }
    }
    if (ve < 0 || px < 0 || py < 0 || pz < 0) {
        s = sd_fail(err, SD_EDATA, "%s: PLY has no vertex element with x, y, z", name);
        goto out;
    }
    if (fe < 0 || pf < 0) {
        s = sd_fail(err, SD_EDATA, "%s: PLY has no face element with vertex_indices (a point cloud is not a mesh)",
                    name);
        goto out;
    }
    if (el[ve].count > UINT32_MAX) {
        s = sd_fail(err, SD_EDATA, "%s: PLY has too many vertices (%llu)", name, (unsigned long long)el[ve].count);
        goto out;
    }
    /* every declared instance needs bytes: refuse counts the data cannot hold
     * before allocating anything */
    {
        size_t remain = (size_t)(data + size - body);
        for (size_t i = 0; i < nel; i++) {
            size_t ms = element_min_size(&el[i], format);
            if (ms && el[i].count > remain / ms) {
                s = sd_fail(err, SD_EDATA, "%s: PLY data truncated (element %s declares %llu)", name, el[i].name,
                            (unsigned long long)el[i].count);
                goto out;
            }
        }
    }
    s = mesh_alloc(m, (size_t)el[ve].count, (size_t)el[fe].count, err);
    if (s)
        goto out;

    ply_reader r = {body, data + size, format, name, err};
    for (size_t i = 0; i < nel; i++) {
        const ply_element *e = &el[i];
        if (e->nprops == 0 || e->count == 0)
            continue;
        if ((long)i != ve && (long)i != fe && format != PLY_ASCII && !element_has_list(e)) {
            size_t ms = element_min_size(e, format); /* exact for fixed-size elements */
            if (e->count > (size_t)(r.end - r.p) / ms) {
                s = sd_fail(err, SD_EDATA, "%s: PLY data truncated", name);
                goto out;
            }
            r.p += (size_t)e->count * ms;
            continue;
        }
        for (uint64_t n = 0; n < e->count; n++) {
            for (size_t k = 0; k < e->nprops; k++) {
                const ply_prop *p = &e->props[k];
                int64_t iv;
                double dv;
                if (p->count_type == PT_NONE) {
                    if (ply_value(&r, p->type, &iv, &dv)) {
                        s = err ? err->code : SD_EDATA;
                        goto out;
                    }
                    if ((long)i == ve) {
                        if ((int)k == px)
                            m->v[3 * n] = dv;
                        else if ((int)k == py)
                            m->v[3 * n + 1] = dv;
                        else if ((int)k == pz)
                            m->v[3 * n + 2] = dv;
                    }
                    continue;
                }
                if (ply_value(&r, p->count_type, &iv, &dv)) {
                    s = err ? err->code : SD_EDATA;
                    goto out;
                }
                int64_t cnt = iv;
                int isface = (long)i == fe && (int)k == pf;
                if (cnt < 0 || (isface && cnt != 3)) {
                    s = sd_fail(err, SD_EDATA, "%s: face %llu has %lld vertices (only triangles are supported)", name,
                                (unsigned long long)n, (long long)cnt);
                    goto out;
                }
                if (format != PLY_ASCII && !isface) {
                    size_t ts = (size_t)type_size(p->type);
                    if ((uint64_t)cnt > (size_t)(r.end - r.p) / ts) {
                        s = sd_fail(err, SD_EDATA, "%s: PLY data truncated", name);
                        goto out;
                    }
                    r.p += (size_t)cnt * ts;
                    continue;
                }
                for (int64_t c = 0; c < cnt; c++) {
                    if (ply_value(&r, p->type, &iv, &dv)) {
                        s = err ? err->code : SD_EDATA;
                        goto out;
                    }
                    if (isface) {
                        if (iv < 0 || iv > (int64_t)UINT32_MAX) {
                            s = sd_fail(err, SD_EDATA, "%s: face %llu has vertex index %lld out of range", name,
                                        (unsigned long long)n, (long long)iv);
                            goto out;
                        }
                        m->f[3 * n + (size_t)c] = (uint32_t)iv;
                    }
                }
            }
        }
    }
    /* trailing bytes (binary) or whitespace (ascii) are ignored */
out:
    free_elements(el, nel);
    if (s)
        mesh_free(m);
    return s;
}

static int is_ply_data(const void *data, size_t size)
{
    const unsigned char *d = data;
    return size >= 4 && memcmp(d, "ply", 3) == 0 && (d[3] == '\n' || d[3] == '\r');
}

/* ------------------------------------------------------------------ */
/* assimp reader                                                        */

typedef struct {
    double x, y, z;
    uint32_t idx;
} weld_key;

static int cmp_weld(const void *a, const void *b)
{
    const weld_key *p = a, *q = b;
    if (p->x != q->x)
        return p->x < q->x ? -1 : 1;
    if (p->y != q->y)
        return p->y < q->y ? -1 : 1;
    if (p->z != q->z)
        return p->z < q->z ? -1 : 1;
    return (p->idx > q->idx) - (p->idx < q->idx);
}

/* Weld vertices at bit-identical positions (numbering by first use) and
 * drop faces that the weld collapses. */
static sd_status weld_exact(mesh *m, const char *name, sd_error *err)
{
    if (m->nv == 0)
        return SD_OK;
    weld_key *k = malloc(m->nv * sizeof *k);
    uint32_t *rep = malloc(m->nv * sizeof *rep);
    uint32_t *newid = malloc(m->nv * sizeof *newid);
    if (!k || !rep || !newid) {
        free(k);
        free(rep);
        free(newid);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    }
    for (size_t i = 0; i < m->nv; i++) {
        k[i].x = m->v[3 * i];
        k[i].y = m->v[3 * i + 1];
        k[i].z = m->v[3 * i + 2];
        k[i].idx = (uint32_t)i;
    }
    qsort(k, m->nv, sizeof *k, cmp_weld);
    for (size_t i = 0; i < m->nv;) {
        size_t j = i;
        while (j < m->nv && k[j].x == k[i].x && k[j].y == k[i].y && k[j].z == k[i].z)
            j++;
        for (size_t q = i; q < j; q++)
            rep[k[q].idx] = k[i].idx; /* smallest index of the group */
        i = j;
    }
    size_t nv = 0;
    for (size_t i = 0; i < m->nv; i++) {
        if (rep[i] == i) {
            newid[i] = (uint32_t)nv;
            if (nv != i)
                memcpy(m->v + 3 * nv, m->v + 3 * i, 3 * sizeof *m->v);
            nv++;
        }
    }
    size_t nf = 0;
    for (size_t f = 0; f < m->nf; f++) {
        uint32_t a = newid[rep[m->f[3 * f]]], b = newid[rep[m->f[3 * f + 1]]], c = newid[rep[m->f[3 * f + 2]]];
        if (a == b || b == c || a == c)
            continue;
        m->f[3 * nf] = a;
        m->f[3 * nf + 1] = b;
        m->f[3 * nf + 2] = c;
        nf++;
    }
    m->nv = nv;
    m->nf = nf;
    free(k);
    free(rep);
    free(newid);
    return SD_OK;
}

typedef struct {
    unsigned mesh;
    double xf[16];
} mesh_instance;

static void mat_from_ai(const struct aiMatrix4x4 *a, double out[16])
{
    const float src[16] = {a->a1, a->a2, a->a3, a->a4, a->b1, a->b2, a->b3, a->b4,
                           a->c1, a->c2, a->c3, a->c4, a->d1, a->d2, a->d3, a->d4};
    for (int i = 0; i < 16; i++)
        out[i] = src[i];
}

static void mat_mul4(const double a[16], const double b[16], double out[16])
{
    double r[16];
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) {
            double s = 0.0;
            for (int k = 0; k < 4; k++)
                s += a[4 * i + k] * b[4 * k + j];
            r[4 * i + j] = s;
        }
    memcpy(out, r, sizeof r);
}

static int mat_is_identity(const double m[16])
{
    for (int i = 0; i < 16; i++)
        if (m[i] != ((i % 5) == 0 ? 1.0 : 0.0))
            return 0;
    return 1;
}

#define SCENE_MAX_NODES 100000
#define SCENE_MAX_DEPTH 256

/* Instances of meshes in the node tree, depth first, with accumulated
 * transforms. */
static sd_status collect_instances(const struct aiScene *sc, const char *name, mesh_instance **out, size_t *nout,
                                   sd_error *err)
{
    typedef struct {
        const struct aiNode *node;
        double xf[16];
        int depth;
    } frame;
    size_t cap = 16, n = 0, visited = 0, sp = 0, scap = 16;
    mesh_instance *inst = malloc(cap * sizeof *inst);
    frame *stack = malloc(scap * sizeof *stack);
    sd_status s = SD_OK;
    if (!inst || !stack) {
        s = sd_fail(err, SD_EFAIL, "%s: out of memory", name);
        goto fail;
    }
    if (!sc->mRootNode) {
        for (unsigned i = 0; i < sc->mNumMeshes; i++) {
            if (n == cap) {
                mesh_instance *g = realloc(inst, 2 * cap * sizeof *g);
                if (!g) {
                    s = sd_fail(err, SD_EFAIL, "%s: out of memory", name);
                    goto fail;
                }
                inst = g;
                cap *= 2;
            }
            inst[n].mesh = i;
            for (int k = 0; k < 16; k++)
                inst[n].xf[k] = (k % 5) == 0 ? 1.0 : 0.0;
            n++;
        }
        free(stack);
        *out = inst;
        *nout = n;
        return SD_OK;
    }
    stack[0].node = sc->mRootNode;
    mat_from_ai(&sc->mRootNode->mTransformation, stack[0].xf);
    stack[0].depth = 0;
    sp = 1;
    while (sp > 0) {
        frame fr = stack[--sp];
        if (++visited > SCENE_MAX_NODES || fr.depth > SCENE_MAX_DEPTH) {
            s = sd_fail(err, SD_EDATA, "%s: scene graph too large or too deep", name);
            goto fail;
        }
        const struct aiNode *nd = fr.node;
        for (unsigned i = 0; i < nd->mNumMeshes; i++) {
            if (!nd->mMeshes || nd->mMeshes[i] >= sc->mNumMeshes) {
                s = sd_fail(err, SD_EDATA, "%s: scene node refers to a missing mesh", name);
                goto fail;
            }
            if (n == cap) {
                mesh_instance *g = realloc(inst, 2 * cap * sizeof *g);
                if (!g) {
                    s = sd_fail(err, SD_EFAIL, "%s: out of memory", name);
                    goto fail;
                }
                inst = g;
                cap *= 2;
            }
            inst[n].mesh = nd->mMeshes[i];
            memcpy(inst[n].xf, fr.xf, sizeof fr.xf);
            n++;
        }
        /* push children in reverse so they are visited in order */
        for (unsigned i = nd->mNumChildren; i-- > 0;) {
            const struct aiNode *ch = nd->mChildren ? nd->mChildren[i] : NULL;
            if (!ch)
                continue;
            if (sp == scap) {
                frame *g = realloc(stack, 2 * scap * sizeof *g);
                if (!g) {
                    s = sd_fail(err, SD_EFAIL, "%s: out of memory", name);
                    goto fail;
                }
                stack = g;
                scap *= 2;
            }
            double local[16];
            mat_from_ai(&ch->mTransformation, local);
            mat_mul4(fr.xf, local, stack[sp].xf);
            stack[sp].node = ch;
            stack[sp].depth = fr.depth + 1;
            sp++;
        }
    }
    free(stack);
    *out = inst;
    *nout = n;
    return SD_OK;
fail:
    free(inst);
    free(stack);
    return s;
}

static sd_status from_scene(const struct aiScene *sc, const char *name, mesh *m, sd_error *err)
{
    memset(m, 0, sizeof *m);
    if (!sc) {
        const char *why = aiGetErrorString();
        return sd_fail(err, SD_EDATA, "%s: cannot read: %s", name, why && *why ? why : "unknown format");
    }
    if (sc->mFlags & AI_SCENE_FLAGS_INCOMPLETE)
        return sd_fail(err, SD_EDATA, "%s: incomplete scene", name);
    if (sc->mNumMeshes == 0 || !sc->mMeshes)
        return sd_fail(err, SD_EDATA, "%s: contains no mesh", name);
    mesh_instance *inst;
    size_t ninst;
    sd_status s = collect_instances(sc, name, &inst, &ninst, err);
    if (s)
        return s;
    if (ninst == 0) {
        free(inst);
        return sd_fail(err, SD_EDATA, "%s: contains no mesh", name);
    }
    size_t nv = 0, nf = 0;
    int deindexed = 1;
    for (size_t q = 0; q < ninst; q++) {
        const struct aiMesh *am = sc->mMeshes[inst[q].mesh];
        if (!am || (am->mNumVertices && !am->mVertices) || (am->mNumFaces && !am->mFaces)) {
            free(inst);
            return sd_fail(err, SD_EDATA, "%s: mesh %u is empty or broken", name, inst[q].mesh);
        }
        if (am->mPrimitiveTypes & (aiPrimitiveType_POINT | aiPrimitiveType_LINE)) {
            free(inst);
            return sd_fail(err, SD_EDATA, "%s: contains points or lines, not only triangles", name);
        }
        for (unsigned f = 0; f < am->mNumFaces; f++) {
            if (am->mFaces[f].mNumIndices != 3 || !am->mFaces[f].mIndices) {
                unsigned k = am->mFaces[f].mNumIndices;
                free(inst);
                return sd_fail(err, SD_EDATA, "%s: face %u has %u vertices (only triangles are supported)", name, f,
                               k);
            }
            for (int c = 0; c < 3; c++)
                if (am->mFaces[f].mIndices[c] >= am->mNumVertices) {
                    free(inst);
                    return sd_fail(err, SD_EDATA, "%s: face %u has vertex index %u out of range", name, f,
                                   am->mFaces[f].mIndices[c]);
                }
        }
        if (am->mNumVertices > (size_t)UINT32_MAX - nv || am->mNumFaces > SIZE_MAX / 3 - nf) {
            free(inst);
            return sd_fail(err, SD_EDATA, "%s: too many vertices", name);
        }
        nv += am->mNumVertices;
        nf += am->mNumFaces;
        if ((size_t)am->mNumVertices != 3 * (size_t)am->mNumFaces)
            deindexed = 0;
    }
    s = mesh_alloc(m, nv, nf, err);
    if (s) {
        free(inst);
        return s;
    }
    unsigned char *seen = deindexed ? calloc(nv ? nv : 1, 1) : NULL;
    if (deindexed && !seen) {
        free(inst);
        mesh_free(m);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    }
    size_t vo = 0, fo = 0;
    for (size_t q = 0; q < ninst; q++) {
        const struct aiMesh *am = sc->mMeshes[inst[q].mesh];
        const double *x = inst[q].xf;
        int ident = mat_is_identity(x);
        for (unsigned i = 0; i < am->mNumVertices; i++) {
            double p[3] = {am->mVertices[i].x, am->mVertices[i].y, am->mVertices[i].z};
            double *d = m->v + 3 * (vo + i);
            if (ident) {
                d[0] = p[0];
                d[1] = p[1];
                d[2] = p[2];
            } else {
                for (int r = 0; r < 3; r++)
                    d[r] = x[4 * r] * p[0] + x[4 * r + 1] * p[1] + x[4 * r + 2] * p[2] + x[4 * r + 3];
            }
        }
        double det = x[0] * (x[5] * x[10] - x[6] * x[9]) - x[1] * (x[4] * x[10] - x[6] * x[8]) +
                     x[2] * (x[4] * x[9] - x[5] * x[8]);
        for (unsigned f = 0; f < am->mNumFaces; f++) {
            const unsigned *ix = am->mFaces[f].mIndices;
            uint32_t *t = m->f + 3 * (fo + f);
            t[0] = (uint32_t)(vo + ix[0]);
            t[1] = (uint32_t)(vo + (det < 0 ? ix[2] : ix[1]));
            t[2] = (uint32_t)(vo + (det < 0 ? ix[1] : ix[2]));
            if (seen)
                for (int c = 0; c < 3; c++) {
                    if (seen[t[c]])
                        deindexed = 0;
                    seen[t[c]] = 1;
                }
        }
        vo += am->mNumVertices;
        fo += am->mNumFaces;
    }
    free(seen);
    free(inst);
    for (size_t i = 0; i < 3 * m->nv; i++)
        if (!isfinite(m->v[i])) {
            size_t vi = i / 3;
            mesh_free(m);
            return sd_fail(err, SD_EDATA, "%s: vertex %zu has a non-finite coordinate", name, vi);
        }
    if (deindexed) {
        s = weld_exact(m, name, err);
        if (s) {
            mesh_free(m);
            return s;
        }
    }
    return SD_OK;
}

/* ------------------------------------------------------------------ */

static sd_status finish_read(sd_status s, const char *name, mesh *m, sd_error *err)
{
    if (s)
        return s;
    s = mesh_validate(m, name, err);
    if (s)
        mesh_free(m);
    return s;
}

static const char *extension(const char *path)
{
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(slash ? slash : path, '.');
    return dot ? dot + 1 : "";
}

static int ext_is(const char *ext, const char *want)
{
    size_t n = strlen(want);
    if (strlen(ext) != n)
        return 0;
    for (size_t i = 0; i < n; i++)
        if (tolower((unsigned char)ext[i]) != want[i])
            return 0;
    return 1;
}

sd_status mesh_read(const char *path, mesh *m, sd_error *err)
{
    memset(m, 0, sizeof *m);
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return sd_fail(err, SD_EDATA, "%s: cannot open: %s", path, strerror(errno));
    unsigned char head[4] = {0};
    size_t nhead = fread(head, 1, sizeof head, fp);
    if (!is_ply_data(head, nhead) && !ext_is(extension(path), "ply")) {
        fclose(fp);
        const struct aiScene *sc = aiImportFile(path, 0);
        sd_status s = from_scene(sc, path, m, err);
        if (sc)
            aiReleaseImport(sc);
        return finish_read(s, path, m, err);
    }
    /* PLY: read the whole file and parse it here */
    size_t cap = 1 << 16, n = nhead;
    unsigned char *buf = malloc(cap);
    if (!buf) {
        fclose(fp);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", path);
    }
    memcpy(buf, head, nhead);
    for (;;) {
        if (n == cap) {
            if (cap > SIZE_MAX / 2) {
                free(buf);
                fclose(fp);
                return sd_fail(err, SD_EFAIL, "%s: too large", path);
            }
            unsigned char *g = realloc(buf, 2 * cap);
            if (!g) {
                free(buf);
                fclose(fp);
                return sd_fail(err, SD_EFAIL, "%s: out of memory", path);
            }
            buf = g;
            cap *= 2;
        }
        size_t got = fread(buf + n, 1, cap - n, fp);
        n += got;
        if (got == 0)
            break;
    }
    int bad = ferror(fp);
    fclose(fp);
    if (bad) {
        free(buf);
        return sd_fail(err, SD_EDATA, "%s: read error", path);
    }
    sd_status s = ply_parse(buf, n, path, m, err);
    free(buf);
    return finish_read(s, path, m, err);
}

sd_status mesh_read_memory(const void *data, size_t size, const char *hint, mesh *m, sd_error *err)
{
    const char *name = "<memory>";
    memset(m, 0, sizeof *m);
    if (!data || size == 0)
        return sd_fail(err, SD_EDATA, "%s: empty", name);
    if (is_ply_data(data, size) || (hint && ext_is(hint, "ply")))
        return finish_read(ply_parse(data, size, name, m, err), name, m, err);
    if (size > UINT_MAX)
        return sd_fail(err, SD_EDATA, "%s: too large for assimp", name);
    const struct aiScene *sc = aiImportFileFromMemory(data, (unsigned)size, 0, hint ? hint : "");
    sd_status s = from_scene(sc, name, m, err);
    if (sc)
        aiReleaseImport(sc);
    return finish_read(s, name, m, err);
}

/* ------------------------------------------------------------------ */
/* writers                                                              */

static void put_u32le(unsigned char *p, uint32_t x)
{
    for (int i = 0; i < 4; i++)
        p[i] = (unsigned char)(x >> (8 * i));
}

static void put_f64le(unsigned char *p, double d)
{
    uint64_t u;
    memcpy(&u, &d, sizeof u);
    for (int i = 0; i < 8; i++)
        p[i] = (unsigned char)(u >> (8 * i));
}

static void put_f32le(unsigned char *p, float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    put_u32le(p, u);
}

static int write_ply(FILE *fp, const mesh *m)
{
    int ok = fprintf(fp,
                     "ply\nformat binary_little_endian 1.0\ncomment saddle mesh, units mm\n"
                     "element vertex %zu\nproperty double x\nproperty double y\nproperty double z\n"
                     "element face %zu\nproperty list uchar int vertex_indices\nend_header\n",
                     m->nv, m->nf) > 0;
    unsigned char rec[24];
    for (size_t i = 0; ok && i < m->nv; i++) {
        for (int c = 0; c < 3; c++)
            put_f64le(rec + 8 * c, m->v[3 * i + c]);
        ok = fwrite(rec, 1, 24, fp) == 24;
    }
    for (size_t f = 0; ok && f < m->nf; f++) {
        rec[0] = 3;
        for (int c = 0; c < 3; c++)
            put_u32le(rec + 1 + 4 * c, m->f[3 * f + c]);
        ok = fwrite(rec, 1, 13, fp) == 13;
    }
    return ok;
}

static int write_stl(FILE *fp, const mesh *m)
{
    unsigned char hdr[84];
    memset(hdr, 0, sizeof hdr);
    const char *text = "saddle binary STL, units mm";
    memcpy(hdr, text, strlen(text));
    put_u32le(hdr + 80, (uint32_t)m->nf);
    int ok = fwrite(hdr, 1, 84, fp) == 84;
    unsigned char rec[50];
    for (size_t f = 0; ok && f < m->nf; f++) {
        const double *a = m->v + 3 * (size_t)m->f[3 * f];
        const double *b = m->v + 3 * (size_t)m->f[3 * f + 1];
        const double *c = m->v + 3 * (size_t)m->f[3 * f + 2];
        double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
        double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        for (int k = 0; k < 3; k++)
            put_f32le(rec + 4 * k, len > 0 ? (float)(n[k] / len) : 0.0f);
        for (int q = 0; q < 3; q++) {
            const double *p = m->v + 3 * (size_t)m->f[3 * f + q];
            for (int k = 0; k < 3; k++)
                put_f32le(rec + 12 + 12 * q + 4 * k, (float)p[k]);
        }
        rec[48] = rec[49] = 0;
        ok = fwrite(rec, 1, 50, fp) == 50;
    }
    return ok;
}

static int write_obj(FILE *fp, const mesh *m)
{
    int ok = fprintf(fp, "# saddle mesh, units mm\n") > 0;
    for (size_t i = 0; ok && i < m->nv; i++)
        ok = fprintf(fp, "v %.17g %.17g %.17g\n", m->v[3 * i], m->v[3 * i + 1], m->v[3 * i + 2]) > 0;
    for (size_t f = 0; ok && f < m->nf; f++)
        ok = fprintf(fp, "f %lu %lu %lu\n", (unsigned long)m->f[3 * f] + 1, (unsigned long)m->f[3 * f + 1] + 1,
                     (unsigned long)m->f[3 * f + 2] + 1) > 0;
    return ok;
}

sd_status mesh_write(const char *path, const mesh *m, sd_error *err)
{
    const char *ext = extension(path);
    int kind = ext_is(ext, "ply") ? 1 : ext_is(ext, "stl") ? 2 : ext_is(ext, "obj") ? 3 : 0;
    if (!kind)
        return sd_fail(err, SD_EUSAGE, "%s: unknown mesh format (use .ply, .stl or .obj)", path);
    sd_status s = mesh_validate(m, path, err);
    if (s)
        return s;
    if (kind == 1 && m->nv > (size_t)INT32_MAX)
        return sd_fail(err, SD_EDATA, "%s: too many vertices for PLY int indices", path);
    if (kind == 2 && m->nf > UINT32_MAX)
        return sd_fail(err, SD_EDATA, "%s: too many faces for STL", path);
    atomic_file af;
    s = atomic_file_open(&af, path, "wb", err);
    if (s)
        return s;
    int ok = kind == 1 ? write_ply(af.fp, m) : kind == 2 ? write_stl(af.fp, m) : write_obj(af.fp, m);
    return atomic_file_close(&af, ok, err);
}
