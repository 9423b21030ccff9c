#include "paraboloid.h"

#include <float.h>
#include <math.h>
#include <nlopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void parab_defaults(parab_params *p)
{
    memset(p, 0, sizeof *p);
    p->window = 1;
    p->quartic = 0;
    p->taper = 2.0;
    p->max_iter = 200;
    p->tol = 1e-9;
    p->max_tilt = 0.6;
}

void parab_free(parab_fit *f)
{
    if (f) {
        free(f->w);
        f->w = NULL;
        f->n = 0;
    }
}

double parab_height(const parab_fit *f, double x, double y)
{
    const double *q = f->q, *c = f->q4;
    double x2 = x * x, y2 = y * y;
    return q[0] * x2 + q[1] * x * y + q[2] * y2 + q[3] * x + q[4] * y + q[5] + c[0] * x2 * x2 + c[1] * x2 * x * y +
           c[2] * x2 * y2 + c[3] * x * y * y2 + c[4] * y2 * y2;
}

/* ------------------------------------------------------------ small dense */

/* Solve the symmetric positive definite system a x = b (n <= 11) by
 * Cholesky; a and b are overwritten. Returns 0 on success. */
static int chol_solve(double *a, double *b, int n)
{
    for (int j = 0; j < n; j++) {
        double d = a[j * n + j];
        for (int k = 0; k < j; k++)
            d -= a[j * n + k] * a[j * n + k];
        if (!(d > 0.0))
            return -1;
        d = sqrt(d);
        a[j * n + j] = d;
        for (int i = j + 1; i < n; i++) {
            double s = a[i * n + j];
            for (int k = 0; k < j; k++)
                s -= a[i * n + k] * a[j * n + k];
            a[i * n + j] = s / d;
        }
    }
    for (int i = 0; i < n; i++) {
        double s = b[i];
        for (int k = 0; k < i; k++)
            s -= a[i * n + k] * b[k];
        b[i] = s / a[i * n + i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (int k = i + 1; k < n; k++)
            s -= a[k * n + i] * b[k];
        b[i] = s / a[i * n + i];
    }
    return 0;
}

/* ------------------------------------------------------- the quadric fit */

/* Weighted least squares of eq. 3.29 on local coordinates loc (3n), with
 * the design columns scaled by s (x/s, y/s) for conditioning: nt = 6 terms
 * (p_a..p_f), or nt = 11 with the quartic terms x⁴, x³y, x²y², xy³, y⁴
 * appended (q[6..10], 1/mm³). */
static void poly_row(double x, double y, double *a)
{
    double x2 = x * x, y2 = y * y;
    a[0] = x2, a[1] = x * y, a[2] = y2, a[3] = x, a[4] = y, a[5] = 1.0;
    a[6] = x2 * x2, a[7] = x2 * x * y, a[8] = x2 * y2, a[9] = x * y * y2, a[10] = y2 * y2;
}

static int poly_local(const double *loc, const double *w, size_t n, double s, int nt, double *q, double *rss)
{
    double m[PARAB_TERMS * PARAB_TERMS] = {0}, b[PARAB_TERMS] = {0}, a[PARAB_TERMS];
    double is = 1.0 / s;
    for (size_t i = 0; i < n; i++) {
        double wi = w ? w[i] : 1.0;
        if (wi <= 0.0)
            continue;
        double z = loc[3 * i + 2];
        poly_row(loc[3 * i] * is, loc[3 * i + 1] * is, a);
        for (int r = 0; r < nt; r++) {
            double war = wi * a[r];
            b[r] += war * z;
            for (int c = 0; c <= r; c++)
                m[r * nt + c] += war * a[c];
        }
    }
    for (int r = 0; r < nt; r++)
        for (int c = r + 1; c < nt; c++)
            m[r * nt + c] = m[c * nt + r];
    if (chol_solve(m, b, nt))
        return -1;
    double e = 0.0;
    for (size_t i = 0; i < n; i++) {
        double wi = w ? w[i] : 1.0;
        if (wi <= 0.0)
            continue;
        double d = loc[3 * i + 2];
        poly_row(loc[3 * i] * is, loc[3 * i + 1] * is, a);
        for (int r = 0; r < nt; r++)
            d -= b[r] * a[r];
        e += wi * d * d;
    }
    static const int deg[PARAB_TERMS] = {2, 2, 2, 1, 1, 0, 4, 4, 4, 4, 4};
    for (int r = 0; r < PARAB_TERMS; r++)
        q[r] = r < nt ? b[r] * pow(is, deg[r]) : 0.0;
    *rss = e;
    return 0;
}

static void to_local(const double *pts, size_t n, vec3 o, mat3 a, double *loc)
{
    for (size_t i = 0; i < n; i++) {
        vec3 d = vec3_make(pts[3 * i] - o.x, pts[3 * i + 1] - o.y, pts[3 * i + 2] - o.z);
        vec3 l = mat3_apply(a, d);
        loc[3 * i] = l.x;
        loc[3 * i + 1] = l.y;
        loc[3 * i + 2] = l.z;
    }
}

static sd_status fit_in_frame(const double *pts, const double *w, size_t n, vec3 origin, mat3 axes, int nt,
                              double *q, double *rss, sd_error *err)
{
    double *loc = malloc((n ? n : 1) * 3 * sizeof *loc);
    if (!loc)
        return sd_fail(err, SD_EFAIL, "paraboloid: out of memory");
    to_local(pts, n, origin, axes, loc);
    double s = 0.0, ws = 0.0;
    for (size_t i = 0; i < n; i++) {
        double wi = w ? w[i] : 1.0;
        s += wi * (loc[3 * i] * loc[3 * i] + loc[3 * i + 1] * loc[3 * i + 1]);
        ws += wi;
    }
    s = ws > 0.0 ? sqrt(s / ws) : 1.0;
    if (!(s > 0.0))
        s = 1.0;
    int bad = poly_local(loc, w, n, s, nt, q, rss);
    free(loc);
    if (bad)
        return sd_fail(err, SD_EDATA, "paraboloid: the quadric fit is singular (the weighted points do not span a surface patch)");
    return SD_OK;
}

sd_status parab_quadric(const double *pts, const double *w, size_t n, vec3 origin, mat3 axes, double q[6],
                        double *rss, sd_error *err)
{
    double qq[PARAB_TERMS];
    sd_status st = fit_in_frame(pts, w, n, origin, axes, 6, qq, rss, err);
    if (!st)
        memcpy(q, qq, 6 * sizeof *q);
    return st;
}

/* ------------------------------------------------------- the axis search */

/* Rotation by the vector (t0, t1, 0) given in the frame's own coordinates. */
static mat3 tilt_rot(const double *t)
{
    double ang = hypot(t[0], t[1]);
    if (ang == 0.0)
        return mat3_identity();
    return mat3_axis_angle(vec3_make(t[0], t[1], 0.0), ang);
}

/* The stationary point (s0, h0) of the quadric part q[0..5] in its frame:
 * the in-plane point where the gradient vanishes and the height there.
 * Along a principal direction with a coefficient near 0 the point is not
 * determined and stays at 0 (returns 1: degenerate). */
static int quad_stationary(const double *q, double s0[2], double *h0)
{
    double qa = q[0], qb2 = 0.5 * q[1], qc = q[2];
    double mid = 0.5 * (qa + qc), rad = hypot(0.5 * (qa - qc), qb2);
    double lam[2] = {mid - rad, mid + rad};
    double th = 0.5 * atan2(2.0 * qb2, qa - qc);      /* direction of lam[1] */
    double u[2][2] = {{-sin(th), cos(th)}, {cos(th), sin(th)}};
    double scale = fmax(fabs(lam[0]), fabs(lam[1]));
    int degenerate = 0;
    s0[0] = s0[1] = 0.0;
    for (int k = 0; k < 2; k++) {
        if (scale > 0.0 && fabs(lam[k]) > 1e-6 * scale) {
            double gu = q[3] * u[k][0] + q[4] * u[k][1];
            s0[0] -= 0.5 * gu / lam[k] * u[k][0];
            s0[1] -= 0.5 * gu / lam[k] * u[k][1];
        } else {
            degenerate = 1;
        }
    }
    *h0 = q[5] + 0.5 * (q[3] * s0[0] + q[4] * s0[1]);
    return degenerate;
}

typedef struct {
    const double *loc0;     /* 3n local coordinates in the base frame */
    double *loc;            /* 3n scratch: in the tilted frame, about its settled origin */
    const double *w;
    size_t n;
    int nt;                 /* terms of the fitted polynomial: 6 or 11 (PARAB_TERMS) */
    double s;               /* design scale */
    double wsum;
    double off[3];          /* settled origin in the tilted frame, relative to the base origin */
    double q[PARAB_TERMS];  /* the fit there */
    int degenerate;
    int evals;
    int failed;
} axis_ctx;

/* Mean weighted squared residual of the fit with z tilted by t. The
 * quadric alone is invariant under translation, so its residual does not
 * depend on where the origin is; with the quartic terms it does (a shift
 * turns quartic into cubic terms), and the origin is settled on the
 * stationary point of the fit's quadric part (p_d = p_e = p_f = 0) by
 * fixed-point steps before the residual is taken. */
static double axis_objective(const double *t, axis_ctx *c)
{
    mat3 e = tilt_rot(t);
    mat3 et = mat3_transpose(e);
    for (size_t i = 0; i < c->n; i++) {
        vec3 l = mat3_apply(et, vec3_make(c->loc0[3 * i], c->loc0[3 * i + 1], c->loc0[3 * i + 2]));
        c->loc[3 * i] = l.x;
        c->loc[3 * i + 1] = l.y;
        c->loc[3 * i + 2] = l.z;
    }
    double rss = 0.0;
    c->evals++;
    c->off[0] = c->off[1] = c->off[2] = 0.0;
    int steps = c->nt > 6 ? 100 : 1;
    for (int it = 0; it < steps; it++) {
        if (poly_local(c->loc, c->w, c->n, c->s, c->nt, c->q, &rss)) {
            c->failed = 1;
            return HUGE_VAL;
        }
        if (c->nt <= 6)
            break;
        double s0[2], h0;
        c->degenerate = quad_stationary(c->q, s0, &h0);
        double mv = hypot(hypot(s0[0], s0[1]), h0);
        if (mv < 1e-12 * (1.0 + c->s))
            break;
        for (size_t i = 0; i < c->n; i++) {
            c->loc[3 * i] -= s0[0];
            c->loc[3 * i + 1] -= s0[1];
            c->loc[3 * i + 2] -= h0;
        }
        c->off[0] += s0[0];
        c->off[1] += s0[1];
        c->off[2] += h0;
        if (it == steps - 1)
            c->failed = 2;      /* the origin did not settle */
    }
    return rss / c->wsum;
}

static double nlopt_axis(unsigned n, const double *x, double *grad, void *data)
{
    (void)n;
    (void)grad;
    return axis_objective(x, data);
}

/* Gradient and Hessian of the objective by central differences. */
static void axis_derivs(axis_ctx *c, const double *t, double h, double g[2], double H[3])
{
    double f0 = axis_objective(t, c);
    double tp[2];
    double f[2][2];
    for (int k = 0; k < 2; k++) {
        for (int s = 0; s < 2; s++) {
            tp[0] = t[0];
            tp[1] = t[1];
            tp[k] += s ? h : -h;
            f[k][s] = axis_objective(tp, c);
        }
        g[k] = (f[k][1] - f[k][0]) / (2.0 * h);
    }
    H[0] = (f[0][1] - 2.0 * f0 + f[0][0]) / (h * h);
    H[2] = (f[1][1] - 2.0 * f0 + f[1][0]) / (h * h);
    double fpp, fpm, fmp, fmm;
    tp[0] = t[0] + h, tp[1] = t[1] + h, fpp = axis_objective(tp, c);
    tp[0] = t[0] + h, tp[1] = t[1] - h, fpm = axis_objective(tp, c);
    tp[0] = t[0] - h, tp[1] = t[1] + h, fmp = axis_objective(tp, c);
    tp[0] = t[0] - h, tp[1] = t[1] - h, fmm = axis_objective(tp, c);
    H[1] = (fpp - fpm - fmp + fmm) / (4.0 * h * h);
}

/* One solve with fixed weights: the axis by NLopt + Newton polish, then
 * the closed-form turn and translation. base: origin ob, rows ab. x_ref:
 * the x axis to keep the sign of. */
typedef struct {
    vec3 o;
    mat3 a;                 /* rows x, y, z */
    double q[PARAB_TERMS];
    double rss;
    int degenerate;
    double newton_step, grad, hess[2];
    int evals, code, at_bound;
} solve_out;

static sd_status solve_fixed(const artic_patch *pt, const double *w, const parab_params *p, vec3 ob, mat3 ab,
                             solve_out *out, sd_error *err)
{
    size_t n = pt->n;
    double *loc0 = malloc(3 * n * sizeof *loc0), *loc = malloc(3 * n * sizeof *loc);
    if (!loc0 || !loc) {
        free(loc0);
        free(loc);
        return sd_fail(err, SD_EFAIL, "paraboloid: out of memory");
    }
    to_local(pt->p, n, ob, ab, loc0);
    axis_ctx c;
    memset(&c, 0, sizeof c);
    c.loc0 = loc0;
    c.loc = loc;
    c.w = w;
    c.n = n;
    c.nt = p->quartic ? PARAB_TERMS : 6;
    c.s = 1.0;
    double s2 = 0.0;
    for (size_t i = 0; i < n; i++) {
        double wi = w ? w[i] : 1.0;
        c.wsum += wi;
        s2 += wi * (loc0[3 * i] * loc0[3 * i] + loc0[3 * i + 1] * loc0[3 * i + 1]);
    }
    c.s = c.wsum > 0.0 && s2 > 0.0 ? sqrt(s2 / c.wsum) : 1.0;
    sd_status st = SD_OK;
    double t[2] = {0.0, 0.0};
    nlopt_opt opt = nlopt_create(NLOPT_LN_BOBYQA, 2);
    if (!opt) {
        st = sd_fail(err, SD_EFAIL, "paraboloid: nlopt_create failed");
        goto done;
    }
    double lb[2] = {-p->max_tilt, -p->max_tilt}, ub[2] = {p->max_tilt, p->max_tilt};
    double step[2] = {0.02, 0.02};
    nlopt_set_lower_bounds(opt, lb);
    nlopt_set_upper_bounds(opt, ub);
    nlopt_set_initial_step(opt, step);
    nlopt_set_min_objective(opt, nlopt_axis, &c);
    nlopt_set_xtol_abs1(opt, 1e-12);
    nlopt_set_maxeval(opt, 5000);
    double fmin;
    nlopt_result code = nlopt_optimize(opt, t, &fmin);
    nlopt_destroy(opt);
    out->code = (int)code;
    if (c.failed) {
        st = sd_fail(err, SD_EDATA, c.failed == 2 ? "paraboloid: the origin of the quartic fit did not settle on its "
                                                    "stationary point during the axis search"
                                                  : "paraboloid: the fit became singular during the axis search");
        goto done;
    }
    if (code < 0) {
        st = sd_fail(err, SD_EFAIL, "paraboloid: the NLopt axis search failed (code %d)", (int)code);
        goto done;
    }
    /* Newton polish and check: a few steps with the central-difference
     * Hessian; the last step's length is the convergence figure. */
    double g[2] = {0, 0}, H[3] = {0, 0, 0}, last = 0.0;
    double f0 = axis_objective(t, &c);
    for (int k = 0; k < 6; k++) {
        axis_derivs(&c, t, 1e-4, g, H);
        double det = H[0] * H[2] - H[1] * H[1];
        if (!(H[0] > 0.0 && det > 0.0)) {
            last = NAN;
            break;
        }
        double d0 = -(H[2] * g[0] - H[1] * g[1]) / det, d1 = -(-H[1] * g[0] + H[0] * g[1]) / det;
        last = hypot(d0, d1);
        if (last > 0.05)
            break;
        double tn[2] = {t[0] + d0, t[1] + d1};
        double fn = axis_objective(tn, &c);
        if (fn <= f0) {
            t[0] = tn[0];
            t[1] = tn[1];
            f0 = fn;
        }
        if (last < 1e-13)
            break;
    }
    axis_derivs(&c, t, 1e-4, g, H);
    out->newton_step = last;
    out->grad = hypot(g[0], g[1]) * c.wsum;
    {
        double m = 0.5 * (H[0] + H[2]), d = hypot(0.5 * (H[0] - H[2]), H[1]);
        out->hess[0] = (m - d) * c.wsum;
        out->hess[1] = (m + d) * c.wsum;
    }
    out->at_bound = fabs(t[0]) >= p->max_tilt * (1 - 1e-9) || fabs(t[1]) >= p->max_tilt * (1 - 1e-9);
    out->evals = c.evals;

    /* closed form for the other four degrees of freedom */
    {
        mat3 e = tilt_rot(t);
        mat3 at = mat3_mul(mat3_transpose(e), ab);      /* rows of the tilted frame */
        vec3 xt = mat3_row(at, 0), yt = mat3_row(at, 1), zt = mat3_row(at, 2);
        axis_objective(t, &c);      /* c.loc: coordinates in `at` about the settled origin c.off */
        if (c.failed) {
            st = sd_fail(err, SD_EDATA, "paraboloid: the fit is singular");
            goto done;
        }
        const double *q = c.q;
        /* f(x, y) = [x y] Q [x y]^T + g.[x y] + p_f with Q = [[p_a, p_b/2], [p_b/2, p_c]] */
        double qa = q[0], qb2 = 0.5 * q[1], qc = q[2];
        double mid = 0.5 * (qa + qc), rad = hypot(0.5 * (qa - qc), qb2);
        double lmax = mid + rad, lmin = mid - rad;
        double th = 0.5 * atan2(2.0 * qb2, qa - qc);      /* direction of lmax */
        double umax[2] = {cos(th), sin(th)}, umin[2] = {-sin(th), cos(th)};
        double s0[2], h0;
        out->degenerate = quad_stationary(q, s0, &h0);
        s0[0] += c.off[0];
        s0[1] += c.off[1];
        h0 += c.off[2];
        vec3 o = vec3_add(ob, vec3_make(0, 0, 0));
        o = vec3_axpy(s0[0], xt, o);
        o = vec3_axpy(s0[1], yt, o);
        o = vec3_axpy(h0, zt, o);
        /* z out of the bone: along the weighted mean normal */
        vec3 nbar = vec3_make(0, 0, 0);
        for (size_t i = 0; i < n; i++) {
            double wi = w ? w[i] : 1.0;
            nbar = vec3_axpy(wi, vec3_make(pt->nrm[3 * i], pt->nrm[3 * i + 1], pt->nrm[3 * i + 2]), nbar);
        }
        double sz = vec3_dot(nbar, zt) >= 0.0 ? 1.0 : -1.0;
        /* convex direction: the smaller coefficient once z points out */
        const double *ux = sz * lmin <= sz * lmax ? umin : umax;
        vec3 z = vec3_scale(zt, sz);
        vec3 x = vec3_unit(vec3_add(vec3_scale(xt, ux[0]), vec3_scale(yt, ux[1])));
        if (vec3_dot(x, mat3_row(ab, 0)) < 0.0)
            x = vec3_scale(x, -1.0);
        vec3 y = vec3_cross(z, x);
        out->o = o;
        out->a = mat3_orthonormalize(mat3_from_rows(x, y, z));
        if ((st = fit_in_frame(pt->p, w, n, out->o, out->a, c.nt, out->q, &out->rss, err)))
            goto done;
    }
done:
    free(loc0);
    free(loc);
    return st;
}

/* ------------------------------------------------------ symmetric window */

/* Signed distance of (x, y) to the polygon (inside positive). */
static double poly_sdist(const double *px, const double *py, size_t m, double x, double y)
{
    double best = INFINITY;
    int inside = 0;
    for (size_t i = 0, j = m - 1; i < m; j = i++) {
        double ax = px[j], ay = py[j], bx = px[i], by = py[i];
        if ((ay > y) != (by > y)) {
            double xc = ax + (y - ay) * (bx - ax) / (by - ay);
            if (x < xc)
                inside = !inside;
        }
        double ex = bx - ax, ey = by - ay, l2 = ex * ex + ey * ey;
        double t = l2 > 0.0 ? ((x - ax) * ex + (y - ay) * ey) / l2 : 0.0;
        t = t < 0.0 ? 0.0 : t > 1.0 ? 1.0 : t;
        double dx = x - (ax + t * ex), dy = y - (ay + t * ey);
        double d2 = dx * dx + dy * dy;
        if (d2 < best)
            best = d2;
    }
    best = sqrt(best);
    return inside ? best : -best;
}

static sd_status window_weights(const artic_patch *pt, vec3 o, mat3 a, double taper, double *w, sd_error *err)
{
    size_t m = pt->nloop, n = pt->n;
    double *px = malloc((m ? m : 1) * sizeof *px), *py = malloc((m ? m : 1) * sizeof *py);
    if (!px || !py) {
        free(px);
        free(py);
        return sd_fail(err, SD_EFAIL, "paraboloid: out of memory");
    }
    vec3 ax = mat3_row(a, 0), ay = mat3_row(a, 1);
    for (size_t k = 0; k < m; k++) {
        const double *v = pt->p + 3 * pt->loop[k];
        vec3 d = vec3_make(v[0] - o.x, v[1] - o.y, v[2] - o.z);
        px[k] = vec3_dot(d, ax);
        py[k] = vec3_dot(d, ay);
    }
    for (size_t i = 0; i < n; i++) {
        const double *v = pt->p + 3 * i;
        vec3 d = vec3_make(v[0] - o.x, v[1] - o.y, v[2] - o.z);
        double x = vec3_dot(d, ax), y = vec3_dot(d, ay);
        double s = INFINITY;
        for (int k = 0; k < 4; k++) {
            double sx = (k & 1) ? -x : x, sy = (k & 2) ? -y : y;
            double dd = poly_sdist(px, py, m, sx, sy);
            if (dd < s)
                s = dd;
        }
        w[i] = taper > 0.0 ? (s <= 0.0 ? 0.0 : s >= taper ? 1.0 : s / taper) : (s > 0.0 ? 1.0 : 0.0);
    }
    free(px);
    free(py);
    return SD_OK;
}

/* ------------------------------------------------------------ the driver */

static void spec_start(const artic_patch *pt, vec3 *o, mat3 *a)
{
    size_t n = pt->n;
    vec3 c = vec3_make(0, 0, 0), nb = vec3_make(0, 0, 0);
    for (size_t i = 0; i < n; i++) {
        c = vec3_add(c, vec3_make(pt->p[3 * i], pt->p[3 * i + 1], pt->p[3 * i + 2]));
        nb = vec3_add(nb, vec3_make(pt->nrm[3 * i], pt->nrm[3 * i + 1], pt->nrm[3 * i + 2]));
    }
    c = vec3_scale(c, 1.0 / (double)n);
    vec3 z = vec3_unit(nb);
    if (vec3_norm(z) == 0.0)
        z = vec3_make(0, 0, 1);
    /* PCA of the patch projected on the plane normal to z */
    mat3 cov = {{{0}}};
    for (size_t i = 0; i < n; i++) {
        vec3 d = vec3_sub(vec3_make(pt->p[3 * i], pt->p[3 * i + 1], pt->p[3 * i + 2]), c);
        d = vec3_axpy(-vec3_dot(d, z), z, d);
        double dv[3] = {d.x, d.y, d.z};
        for (int r = 0; r < 3; r++)
            for (int k = 0; k < 3; k++)
                cov.m[r][k] += dv[r] * dv[k];
    }
    double ev[3];
    mat3 vecs;
    mat3_sym_eigen(cov, ev, &vecs);
    vec3 x = mat3_col(vecs, 0);
    x = vec3_unit(vec3_axpy(-vec3_dot(x, z), z, x));
    if (vec3_norm(x) == 0.0) {
        x = fabs(z.x) < 0.9 ? vec3_make(1, 0, 0) : vec3_make(0, 1, 0);
        x = vec3_unit(vec3_axpy(-vec3_dot(x, z), z, x));
    }
    vec3 y = vec3_cross(z, x);
    *o = c;
    *a = mat3_from_rows(x, y, z);
}

static sd_status fit_patch(const artic_patch *pt, const parab_params *p, const vec3 *start_origin,
                           const mat3 *start_axes, parab_fit *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    size_t n = pt->n;
    if (n < 6)
        return sd_fail(err, SD_EDATA, "paraboloid: %lu articular vertices; the quadric of eq. 3.27 needs at least 6",
                       (unsigned long)n);
    out->w = malloc(n * sizeof *out->w);
    double *wn = malloc(n * sizeof *wn);
    if (!out->w || !wn) {
        free(wn);
        parab_free(out);
        return sd_fail(err, SD_EFAIL, "paraboloid: out of memory");
    }
    out->n = n;
    vec3 o;
    mat3 a;
    if (start_origin && start_axes) {
        o = *start_origin;
        a = *start_axes;
    } else {
        spec_start(pt, &o, &a);
    }
    for (size_t i = 0; i < n; i++)
        out->w[i] = 1.0;
    /* every vertex of V_S with weight 1 first: the fallback if the window
     * iteration fails */
    solve_out so0, so;
    memset(&so0, 0, sizeof so0);
    sd_status s = solve_fixed(pt, out->w, p, o, a, &so0, err);
    int evals = so0.evals;
    so = so0;
    out->converged = 1;
    out->window_used = 0;
    if (!s && p->window && pt->nloop < 3)
        snprintf(out->window_note, sizeof out->window_note, "the patch has no boundary loop: no window");
    if (!s && p->window && pt->nloop >= 3) {
        int given = start_origin && start_axes;
        if (given) {
            /* start the window iteration from the given frame itself */
            so.o = o;
            so.a = a;
        }
        int ok = 0;
        const char *why = NULL;
        size_t minpos = n / 10 > 6 ? n / 10 : 6;
        for (int it = 1; it <= p->max_iter; it++) {
            if ((s = window_weights(pt, so.o, so.a, p->taper, wn, err)))
                break;
            size_t pos = 0;
            for (size_t i = 0; i < n; i++)
                pos += wn[i] > 0.0;
            if (pos < minpos) {
                why = "fewer than a tenth of V_S lies in the window symmetric about the vertex";
                break;
            }
            solve_out nx;
            memset(&nx, 0, sizeof nx);
            sd_error e2;
            if (solve_fixed(pt, wn, p, so.o, so.a, &nx, &e2)) {
                why = "the fit in the window failed";
                break;
            }
            evals += nx.evals;
            out->iterations = it;
            out->last_move_mm = vec3_dist(nx.o, so.o);
            out->last_turn_rad = rot_angdist(mat3_transpose(nx.a), mat3_transpose(so.a));
            so = nx;
            memcpy(out->w, wn, n * sizeof *wn);
            if (out->last_move_mm < p->tol && out->last_turn_rad < p->tol) {
                ok = 1;
                break;
            }
        }
        if (!s && ok) {
            int saddle0 = so0.q[0] < 0.0 && so0.q[2] > 0.0, saddle1 = so.q[0] < 0.0 && so.q[2] > 0.0;
            if (saddle0 && !saddle1) {
                ok = 0;
                why = "the fit in the window is not a saddle although the whole patch is";
            }
        } else if (!s && !why) {
            why = "the window iteration did not settle";
        }
        if (!s && ok) {
            out->window_used = 1;
        } else if (!s) {
            /* fall back to the whole patch */
            snprintf(out->window_note, sizeof out->window_note,
                     "symmetric window abandoned after %d iterations (%s): fitted to all of V_S with weight 1",
                     out->iterations, why);
            so = so0;
            for (size_t i = 0; i < n; i++)
                out->w[i] = 1.0;
        }
    }
    free(wn);
    if (s) {
        parab_free(out);
        return s;
    }
    out->origin = so.o;
    out->x = mat3_row(so.a, 0);
    out->y = mat3_row(so.a, 1);
    out->z = mat3_row(so.a, 2);
    memcpy(out->q, so.q, sizeof out->q);
    memcpy(out->q4, so.q + 6, sizeof out->q4);
    out->quartic = p->quartic;
    out->rss = so.rss;
    out->degenerate = so.degenerate;
    out->newton_step_rad = so.newton_step;
    out->grad = so.grad;
    out->hess[0] = so.hess[0];
    out->hess[1] = so.hess[1];
    out->evaluations = evals;
    out->nlopt_code = so.code;
    out->wsum = 0.0;
    out->nweighted = 0;
    double s2 = 0.0;
    for (size_t i = 0; i < n; i++) {
        out->wsum += out->w[i];
        out->nweighted += out->w[i] > 0.0;
        vec3 d = vec3_sub(vec3_make(pt->p[3 * i], pt->p[3 * i + 1], pt->p[3 * i + 2]), out->origin);
        double x = vec3_dot(d, out->x), y = vec3_dot(d, out->y);
        s2 += out->w[i] * (x * x + y * y);
    }
    out->rms = out->wsum > 0.0 ? sqrt(out->rss / out->wsum) : NAN;
    /* where the vertex lies: signed distance to the patch's outer boundary
     * in the frame's xy-plane (inside positive) */
    out->vertex_inside_mm = NAN;
    if (pt->nloop >= 3) {
        double *px = malloc(pt->nloop * sizeof *px), *py = malloc(pt->nloop * sizeof *py);
        if (px && py) {
            for (size_t k = 0; k < pt->nloop; k++) {
                const double *v = pt->p + 3 * pt->loop[k];
                vec3 d = vec3_make(v[0] - out->origin.x, v[1] - out->origin.y, v[2] - out->origin.z);
                px[k] = vec3_dot(d, out->x);
                py[k] = vec3_dot(d, out->y);
            }
            out->vertex_inside_mm = poly_sdist(px, py, pt->nloop, 0.0, 0.0);
        }
        free(px);
        free(py);
    }
    double L = out->wsum > 0.0 ? sqrt(s2 / out->wsum) : 1.0;
    out->coef_residual = fmax(fmax(fabs(out->q[1]) * L * L, fabs(out->q[3]) * L), fmax(fabs(out->q[4]) * L, fabs(out->q[5])));
    out->saddle = out->q[0] < 0.0 && out->q[2] > 0.0;
    out->r = out->q[0] != 0.0 ? 1.0 / (2.0 * fabs(out->q[0])) : INFINITY;
    /* If the residuals were independent with variance rss/(sum w - 6),
     * the axis would have covariance 2 sigma^2 H^-1 (H: Hessian of rss). */
    double dof = out->wsum - 6.0;
    if (dof > 0.0 && out->hess[0] > 0.0)
        out->axis_sd_deg = deg_from_rad(sqrt(2.0 * (out->rss / dof) / out->hess[0]));
    else
        out->axis_sd_deg = INFINITY;
    if (so.at_bound) {
        out->converged = 0;
        snprintf(out->window_note + strlen(out->window_note), sizeof out->window_note - strlen(out->window_note),
                 "%sthe axis search stopped at its bound (%.3g rad from its start)", out->window_note[0] ? "; " : "",
                 p->max_tilt);
    }
    return SD_OK;
}

/* The quartic terms need a patch that determines them: on a small or
 * nearly flat one the fit is singular or its origin does not settle, and
 * the quadric of eq. 3.27 alone is fitted instead, with a note. */
sd_status parab_fit_patch(const artic_patch *pt, const parab_params *p, const vec3 *start_origin,
                          const mat3 *start_axes, parab_fit *out, sd_error *err)
{
    if (!p->quartic)
        return fit_patch(pt, p, start_origin, start_axes, out, err);
    sd_error e4;
    sd_status s = fit_patch(pt, p, start_origin, start_axes, out, &e4);
    if (s != SD_EDATA) {
        if (s)
            *err = e4;
        return s;
    }
    parab_params q = *p;
    q.quartic = 0;
    if ((s = fit_patch(pt, &q, start_origin, start_axes, out, err)))
        return s;
    char note[sizeof out->window_note];
    snprintf(note, sizeof note, "quartic terms dropped (%.150s): the quadric of eq. 3.27 alone%s%.100s", e4.msg,
             out->window_note[0] ? "; " : "", out->window_note);
    memcpy(out->window_note, note, sizeof note);
    return SD_OK;
}

/* --------------------------------------------------------- convex circle */

/* The concave part removed before the circle is fitted: the fitted
 * polynomial's terms in y (all but the pure-x ones x², x, 1, x⁴, which
 * belong to the convex profile), monomials y², xy, y and, with the quartic
 * terms, x³y, x²y², xy³, y⁴. */
#define CIRCLE_CONCAVE 7
static void concave_monomials(double x, double y, double *m)
{
    m[0] = y * y, m[1] = x * y, m[2] = y;
    m[3] = x * x * x * y, m[4] = x * x * y * y, m[5] = x * y * y * y, m[6] = y * y * y * y;
}

sd_status parab_circle(const artic_patch *pt, const parab_fit *f, double *r, vec3 *centre, sd_error *err)
{
    size_t n = pt->n;
    if (!(f->q[0] < 0.0))
        return sd_fail(err, SD_EDATA, "paraboloid: the patch is not convex along x_P (p_a = %.6g); no convex circle",
                       f->q[0]);
    double *loc = malloc(3 * n * sizeof *loc);
    if (!loc)
        return sd_fail(err, SD_EFAIL, "paraboloid: out of memory");
    mat3 a = mat3_from_rows(f->x, f->y, f->z);
    to_local(pt->p, n, f->origin, a, loc);
    double r0 = 1.0 / (2.0 * fabs(f->q[0]));
    /* geometric distance to the circle in the x-z plane after removing the
     * concave part g (valid for any extent of the patch, unlike the height
     * of the circle's upper half); parameters c_x, c_z, r and g's
     * coefficients */
    enum { NP = 3 + CIRCLE_CONCAVE };
    int np = f->quartic ? NP : 6;
    double th[NP] = {0.0, -r0, r0, f->q[2], f->q[1], f->q[4], f->q4[1], f->q4[2], f->q4[3], f->q4[4]};
    double lambda = 1e-3, cost = 0.0;
    int ok = 0;
    for (int it = 0; it < 500; it++) {
        double jtj[NP * NP] = {0}, jtr[NP] = {0}, c = 0.0, mono[CIRCLE_CONCAVE];
        for (size_t i = 0; i < n; i++) {
            double x = loc[3 * i], y = loc[3 * i + 1], z = loc[3 * i + 2];
            concave_monomials(x, y, mono);
            double g = 0.0;
            for (int k = 3; k < np; k++)
                g += th[k] * mono[k - 3];
            double dx = x - th[0], dz = z - g - th[1];
            double rho = hypot(dx, dz);
            if (!(rho > 0.0))
                continue;
            double res = rho - th[2];
            double ux = dx / rho, uz = dz / rho;
            double J[NP] = {-ux, -uz, -1.0};
            for (int k = 3; k < np; k++)
                J[k] = -uz * mono[k - 3];
            c += res * res;
            for (int p = 0; p < np; p++) {
                jtr[p] += J[p] * res;
                for (int q = 0; q < np; q++)
                    jtj[p * np + q] += J[p] * J[q];
            }
        }
        cost = c;
        /* Levenberg-Marquardt step */
        double best_step = 0.0;
        int accepted = 0;
        for (int tries = 0; tries < 30 && !accepted; tries++) {
            double m[NP * NP], b[NP];
            for (int p = 0; p < np * np; p++)
                m[p] = jtj[p];
            for (int p = 0; p < np; p++) {
                m[p * np + p] *= 1.0 + lambda;
                b[p] = -jtr[p];
            }
            if (chol_solve(m, b, np)) {
                lambda *= 10.0;
                continue;
            }
            double tn[NP], cn = 0.0;
            for (int p = 0; p < np; p++)
                tn[p] = th[p] + b[p];
            if (!(tn[2] > 0.0)) {
                lambda *= 10.0;
                continue;
            }
            for (size_t i = 0; i < n; i++) {
                double x = loc[3 * i], y = loc[3 * i + 1], z = loc[3 * i + 2];
                concave_monomials(x, y, mono);
                double g = 0.0;
                for (int k = 3; k < np; k++)
                    g += tn[k] * mono[k - 3];
                double res = hypot(x - tn[0], z - g - tn[1]) - tn[2];
                cn += res * res;
            }
            if (cn <= c) {
                best_step = 0.0;
                for (int p = 0; p < np; p++) {
                    best_step = fmax(best_step, fabs(b[p]));
                    th[p] = tn[p];
                }
                cost = cn;
                lambda = fmax(lambda * 0.1, 1e-12);
                accepted = 1;
            } else {
                lambda *= 10.0;
            }
        }
        if (!accepted || best_step < 1e-12 * fmax(1.0, th[2])) {
            ok = 1;     /* no step improves the cost any more: a minimum */
            break;
        }
    }
    free(loc);
    (void)cost;
    if (!ok || !(th[2] > 0.0) || !isfinite(th[2]))
        return sd_fail(err, SD_EDATA, "paraboloid: the convex circle fit did not converge");
    *r = th[2];
    *centre = vec3_axpy(th[1], f->z, vec3_axpy(th[0], f->x, f->origin));
    return SD_OK;
}
