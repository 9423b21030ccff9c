#include "crop.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "spatial_grid.h"

void crop_defaults(crop_params *p)
{
    memset(p, 0, sizeof *p);
    p->mode = CROP_DISTANCE;
    p->distance = 4.0;
    p->grow_angle = CROP_GROW_ANGLE;
    p->grow_distance = -1;      /* CROP_GROW_DISTANCE x distance */
}

typedef struct {
    uint32_t a, b, face;
} edge_rec;

static int edge_cmp(const void *x, const void *y)
{
    const edge_rec *p = x, *q = y;
    if (p->a != q->a)
        return p->a < q->a ? -1 : 1;
    if (p->b != q->b)
        return p->b < q->b ? -1 : 1;
    return p->face < q->face ? -1 : p->face > q->face;
}

sd_status crop_largest_component(const mesh *m, unsigned char *keep, size_t *components, sd_error *err)
{
    return mesh_keep_largest_patch(m, keep, NULL, components, err);
}

sd_status crop_extract(const mesh *m, const unsigned char *keep, mesh *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    uint32_t *map = malloc((m->nv ? m->nv : 1) * sizeof *map);
    if (!map)
        return sd_fail(err, SD_EFAIL, "crop: out of memory");
    size_t nv, nf;
    mesh_patch_vertex_map(m, keep, map, &nv, &nf);
    sd_status s = mesh_alloc(out, nv, nf, err);
    if (s) {
        free(map);
        return s;
    }
    for (size_t i = 0; i < m->nv; i++)
        if (map[i] != UINT32_MAX)
            memcpy(out->v + 3 * (size_t)map[i], m->v + 3 * i, 3 * sizeof(double));
    size_t q = 0;
    for (size_t t = 0; t < m->nf; t++)
        if (keep[t]) {
            for (int k = 0; k < 3; k++)
                out->f[3 * q + k] = map[m->f[3 * t + k]];
            q++;
        }
    free(map);
    return SD_OK;
}

static void centroid(const mesh *m, size_t t, double c[3])
{
    const uint32_t *f = m->f + 3 * t;
    for (int a = 0; a < 3; a++)
        c[a] = (m->v[3 * (size_t)f[0] + a] + m->v[3 * (size_t)f[1] + a] + m->v[3 * (size_t)f[2] + a]) / 3.0;
}

/* (Twice the area times) the normal of face t. */
static void face_cross(const mesh *m, size_t t, double n[3])
{
    const double *a = m->v + 3 * (size_t)m->f[3 * t], *b = m->v + 3 * (size_t)m->f[3 * t + 1],
                 *c = m->v + 3 * (size_t)m->f[3 * t + 2];
    double ab[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, ac[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    n[0] = ab[1] * ac[2] - ab[2] * ac[1];
    n[1] = ab[2] * ac[0] - ab[0] * ac[2];
    n[2] = ab[0] * ac[1] - ab[1] * ac[0];
}

typedef struct {
    double d;
    uint32_t t;
} heap_item;

static void heap_push(heap_item *h, size_t *n, heap_item x)
{
    size_t i = (*n)++;
    while (i > 0) {
        size_t p = (i - 1) / 2;
        if (h[p].d < x.d || (h[p].d == x.d && h[p].t <= x.t))
            break;
        h[i] = h[p];
        i = p;
    }
    h[i] = x;
}

static heap_item heap_pop(heap_item *h, size_t *n)
{
    heap_item top = h[0], x = h[--(*n)];
    size_t i = 0;
    for (;;) {
        size_t l = 2 * i + 1, r = l + 1, c = i;
        heap_item best = x;
        if (l < *n && (h[l].d < best.d || (h[l].d == best.d && h[l].t < best.t))) {
            c = l;
            best = h[l];
        }
        if (r < *n && (h[r].d < best.d || (h[r].d == best.d && h[r].t < best.t))) {
            c = r;
            best = h[r];
        }
        if (c == i)
            break;
        h[i] = h[c];
        i = c;
    }
    if (*n > 0)
        h[i] = x;
    return top;
}

sd_status crop_grow(const mesh *m, unsigned char *keep, double angle_deg, double max_dist, size_t *grown,
                    sd_error *err)
{
    *grown = 0;
    size_t nf = m->nf;
    /* the contact zone's mean normal (area-weighted) */
    double nbar[3] = {0, 0, 0};
    for (size_t t = 0; t < nf; t++)
        if (keep[t]) {
            double n[3];
            face_cross(m, t, n);
            for (int a = 0; a < 3; a++)
                nbar[a] += n[a];
        }
    double ln = sqrt(nbar[0] * nbar[0] + nbar[1] * nbar[1] + nbar[2] * nbar[2]);
    if (!(ln > 0) || !(angle_deg > 0) || !(max_dist > 0))
        return SD_OK;
    double cmin = cos(angle_deg * acos(-1.0) / 180.0);
    /* face adjacency through edges shared by exactly two faces */
    size_t ne = 3 * nf;
    edge_rec *e = malloc((ne ? ne : 1) * sizeof *e);
    uint32_t *adj = malloc((ne ? ne : 1) * sizeof *adj);
    unsigned char *nadj = calloc(nf ? nf : 1, 1), *ok = calloc(nf ? nf : 1, 1);
    double *dist = malloc((nf ? nf : 1) * sizeof *dist), *cen = malloc((nf ? 3 * nf : 1) * sizeof *cen);
    heap_item *h = malloc((ne + nf + 1) * sizeof *h);
    if (!e || !adj || !nadj || !ok || !dist || !cen || !h) {
        free(e);
        free(adj);
        free(nadj);
        free(ok);
        free(dist);
        free(cen);
        free(h);
        return sd_fail(err, SD_EFAIL, "crop: out of memory");
    }
    for (size_t t = 0; t < nf; t++) {
        for (int k = 0; k < 3; k++) {
            uint32_t u = m->f[3 * t + k], v = m->f[3 * t + (k + 1) % 3];
            e[3 * t + (size_t)k] = (edge_rec){u < v ? u : v, u < v ? v : u, (uint32_t)t};
        }
        double n[3];
        face_cross(m, t, n);
        double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        ok[t] = l > 0 && (n[0] * nbar[0] + n[1] * nbar[1] + n[2] * nbar[2]) >= cmin * l * ln;
        centroid(m, t, cen + 3 * t);
        dist[t] = keep[t] ? 0 : INFINITY;
    }
    qsort(e, ne, sizeof *e, edge_cmp);
    for (size_t k = 0; k < ne;) {
        size_t k1 = k + 1;
        while (k1 < ne && e[k1].a == e[k].a && e[k1].b == e[k].b)
            k1++;
        if (k1 - k == 2) {
            uint32_t x = e[k].face, y = e[k + 1].face;
            adj[3 * (size_t)x + nadj[x]++] = y;
            adj[3 * (size_t)y + nadj[y]++] = x;
        }
        k = k1;
    }
    free(e);
    /* multi-source Dijkstra from the contact zone over faces inside the
     * cone, steps between centroids; stop beyond max_dist */
    size_t nh = 0;
    for (size_t t = 0; t < nf; t++)
        if (keep[t])
            heap_push(h, &nh, (heap_item){0, (uint32_t)t});
    while (nh > 0) {
        heap_item it = heap_pop(h, &nh);
        if (it.d > dist[it.t])
            continue;
        for (unsigned k = 0; k < nadj[it.t]; k++) {
            uint32_t w = adj[3 * (size_t)it.t + k];
            if (!ok[w])
                continue;
            const double *a = cen + 3 * (size_t)it.t, *b = cen + 3 * (size_t)w;
            double d = it.d + sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                                   (a[2] - b[2]) * (a[2] - b[2]));
            if (d <= max_dist && d < dist[w]) {
                dist[w] = d;
                heap_push(h, &nh, (heap_item){d, w});     /* at most 3 pushes per face improvement */
            }
        }
    }
    for (size_t t = 0; t < nf; t++)
        if (!keep[t] && isfinite(dist[t])) {
            keep[t] = 1;
            (*grown)++;
        }
    free(adj);
    free(nadj);
    free(ok);
    free(dist);
    free(cen);
    free(h);
    return SD_OK;
}

sd_status crop_mesh(const mesh *in, const mesh *opposing, const crop_params *p, mesh *out, crop_report *rep,
                    sd_error *err)
{
    crop_report local;
    if (!rep)
        rep = &local;
    memset(rep, 0, sizeof *rep);
    memset(out, 0, sizeof *out);
    rep->faces_in = in->nf;
    rep->min_distance = INFINITY;
    sd_status s = SD_OK;
    if (p->mode == CROP_DISTANCE) {
        if (!(p->distance > 0) || !isfinite(p->distance))
            return sd_fail(err, SD_EUSAGE, "crop: distance must be a positive number (got %g)", p->distance);
        if (!(p->grow_angle >= 0 && p->grow_angle < 180) || !isfinite(p->grow_distance))
            return sd_fail(err, SD_EUSAGE, "crop: grow angle must be in [0, 180) degrees and the grow distance finite");
        if (!opposing || opposing->nf == 0)
            return sd_fail(err, SD_EDATA, "crop: the opposing surface has no faces");
    } else if (p->mode == CROP_BOX) {
        for (int a = 0; a < 3; a++)
            if (!(p->box[a] < p->box[a + 3]))
                return sd_fail(err, SD_EUSAGE, "crop: box lower corner must be below the upper corner on every axis");
    } else if (p->mode == CROP_SPHERE) {
        if (!(p->sphere[3] > 0))
            return sd_fail(err, SD_EUSAGE, "crop: sphere radius must be positive");
    } else {
        return sd_fail(err, SD_EUSAGE, "crop: unknown mode");
    }
    unsigned char *keep = calloc(in->nf ? in->nf : 1, 1);
    if (!keep)
        return sd_fail(err, SD_EFAIL, "crop: out of memory");
    sgrid g = {0};
    if (p->mode == CROP_DISTANCE &&
        (s = sgrid_build_triangles(&g, opposing->v, opposing->nv, opposing->f, opposing->nf, err))) {
        free(keep);
        return s;
    }
    for (size_t t = 0; t < in->nf; t++) {
        double c[3];
        centroid(in, t, c);
        int sel = 0;
        if (p->mode == CROP_DISTANCE) {
            double d;
            if (sgrid_nearest_triangle(&g, c, p->distance, &d, NULL) != SIZE_MAX) {
                sel = d < p->distance;
                if (d < rep->min_distance)
                    rep->min_distance = d;
            }
        } else if (p->mode == CROP_BOX) {
            sel = c[0] >= p->box[0] && c[0] <= p->box[3] && c[1] >= p->box[1] && c[1] <= p->box[4] &&
                  c[2] >= p->box[2] && c[2] <= p->box[5];
        } else {
            double dx = c[0] - p->sphere[0], dy = c[1] - p->sphere[1], dz = c[2] - p->sphere[2];
            sel = dx * dx + dy * dy + dz * dz <= p->sphere[3] * p->sphere[3];
        }
        keep[t] = (unsigned char)sel;
        rep->selected += (size_t)sel;
    }
    if (rep->selected == 0 && p->mode == CROP_DISTANCE) {
        /* say how far the surfaces are apart (from a sample of faces) */
        size_t step = in->nf / 1000 + 1;
        for (size_t t = 0; t < in->nf; t += step) {
            double c[3], d;
            centroid(in, t, c);
            if (sgrid_nearest_triangle(&g, c, INFINITY, &d, NULL) != SIZE_MAX && d < rep->min_distance)
                rep->min_distance = d;
        }
    }
    sgrid_free(&g);
    if (rep->selected == 0) {
        free(keep);
        if (p->mode == CROP_DISTANCE)
            return sd_fail(err, SD_EDATA,
                           "crop: no face within %g mm of the opposing surface (nearest face centroid about %.3g mm away)",
                           p->distance, rep->min_distance);
        return sd_fail(err, SD_EDATA, "crop: no face inside the %s", p->mode == CROP_BOX ? "box" : "sphere");
    }
    if ((s = crop_largest_component(in, keep, &rep->components, err))) {
        free(keep);
        return s;
    }
    if (p->mode == CROP_DISTANCE && p->grow_angle > 0) {
        size_t contact = 0;
        for (size_t t = 0; t < in->nf; t++)
            contact += keep[t];
        rep->contact_faces = contact;
        double gd = p->grow_distance >= 0 ? p->grow_distance : CROP_GROW_DISTANCE * p->distance;
        if ((s = crop_grow(in, keep, p->grow_angle, gd, &rep->grown_faces, err))) {
            free(keep);
            return s;
        }
    }
    for (size_t t = 0; t < in->nf; t++)
        rep->kept += keep[t];
    rep->dropped_faces = rep->selected - (rep->kept - rep->grown_faces);
    s = crop_extract(in, keep, out, err);
    free(keep);
    if (s)
        return s;
    rep->vertices_kept = out->nv;
    for (size_t t = 0; t < out->nf; t++) {
        const double *a = out->v + 3 * (size_t)out->f[3 * t], *b = out->v + 3 * (size_t)out->f[3 * t + 1],
                     *c = out->v + 3 * (size_t)out->f[3 * t + 2];
        double ab[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, ac[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double n[3] = {ab[1] * ac[2] - ab[2] * ac[1], ab[2] * ac[0] - ab[0] * ac[2], ab[0] * ac[1] - ab[1] * ac[0]};
        rep->area_kept += 0.5 * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    }
    return SD_OK;
}
