#include "contact_cgal.h"

#include <cmath>
#include <iterator>
#include <new>
#include <vector>

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

namespace {
typedef CGAL::Exact_predicates_inexact_constructions_kernel K;
typedef std::vector<K::Triangle_3>::const_iterator Iterator;
typedef CGAL::AABB_triangle_primitive<K, Iterator> Primitive;
typedef CGAL::AABB_traits<K, Primitive> Traits;
typedef CGAL::AABB_tree<Traits> Tree;
typedef Tree::Intersection_and_primitive_id<K::Segment_3>::Type Hit;
}

struct contact_cgal {
    std::vector<K::Triangle_3> tris;
    std::vector<long> face;
    Tree tree;
};

extern "C" sd_status contact_cgal_new(const mesh *m, const char *name, contact_cgal **out, sd_error *err)
{
    *out = nullptr;
    try {
        contact_cgal *c = new contact_cgal;
        for (size_t f = 0; f < m->nf; f++) {
            K::Point_3 p[3];
            for (int k = 0; k < 3; k++) {
                const double *v = m->v + 3 * (size_t)m->f[3 * f + k];
                p[k] = K::Point_3(v[0], v[1], v[2]);
            }
            K::Triangle_3 t(p[0], p[1], p[2]);
            if (t.is_degenerate())
                continue;
            c->tris.push_back(t);
            c->face.push_back((long)f);
        }
        c->tree.insert(c->tris.begin(), c->tris.end());
        c->tree.build();
        *out = c;
        return SD_OK;
    } catch (const std::exception &e) {
        return sd_fail(err, SD_EFAIL, "%s: CGAL AABB tree: %s", name, e.what());
    }
}

extern "C" void contact_cgal_free(contact_cgal *c)
{
    delete c;
}

extern "C" long contact_cgal_ray(const contact_cgal *c, const double o[3], const double d[3], double tmax, double *t_hit)
{
    if (c->tris.empty() || !(tmax > 0))
        return -1;
    try {
        K::Point_3 a(o[0], o[1], o[2]), b(o[0] + tmax * d[0], o[1] + tmax * d[1], o[2] + tmax * d[2]);
        std::vector<Hit> hits;
        c->tree.all_intersections(K::Segment_3(a, b), std::back_inserter(hits));
        double dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        double best = INFINITY;
        long face = -1;
        for (const Hit &h : hits) {
            double t = INFINITY;
            if (const K::Point_3 *p = boost::get<K::Point_3>(&h.first)) {
                t = ((p->x() - o[0]) * d[0] + (p->y() - o[1]) * d[1] + (p->z() - o[2]) * d[2]) / dd;
            } else if (const K::Segment_3 *s = boost::get<K::Segment_3>(&h.first)) {
                for (int k = 0; k < 2; k++) {   /* in the triangle's plane: its nearer end */
                    const K::Point_3 &p = s->vertex(k);
                    double tk = ((p.x() - o[0]) * d[0] + (p.y() - o[1]) * d[1] + (p.z() - o[2]) * d[2]) / dd;
                    if (tk < t)
                        t = tk;
                }
            }
            long f = c->face[(size_t)(h.second - c->tris.begin())];
            if (t > 0 && (t < best || (t == best && f < face))) {
                best = t;
                face = f;
            }
        }
        if (face >= 0)
            *t_hit = best;
        return face;
    } catch (...) {
        return -1;
    }
}
