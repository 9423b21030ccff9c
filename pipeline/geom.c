/* Geometry shared by every stage; see geom.h. Pure functions on value
 * types: no global state, no allocation, no exit(). Equation numbers refer
 * to the thesis (SPEC §4). */
#include "geom.h"

#include <float.h>
#include <math.h>

static const double GEOM_PI = 3.14159265358979323846264338327950288;

/* ---------------------------------------------------------------- vec3 */

vec3 vec3_make(double x, double y, double z)
{
    vec3 v = {x, y, z};
    return v;
}

vec3 vec3_add(vec3 a, vec3 b) { return vec3_make(a.x + b.x, a.y + b.y, a.z + b.z); }
vec3 vec3_sub(vec3 a, vec3 b) { return vec3_make(a.x - b.x, a.y - b.y, a.z - b.z); }
vec3 vec3_scale(vec3 a, double s) { return vec3_make(a.x * s, a.y * s, a.z * s); }

vec3 vec3_axpy(double s, vec3 a, vec3 b)
{
    return vec3_make(s * a.x + b.x, s * a.y + b.y, s * a.z + b.z);
}

double vec3_dot(vec3 a, vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }

vec3 vec3_cross(vec3 a, vec3 b)
{
    return vec3_make(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}

/* sqrt of the sum of squares; rescaled only when that sum would overflow or
 * lose precision to underflow, so the common case is a single sqrt. */
double vec3_norm(vec3 a)
{
    double s = a.x * a.x + a.y * a.y + a.z * a.z;
    if (s >= DBL_MIN && s <= DBL_MAX)
        return sqrt(s);
    double m = fmax(fabs(a.x), fmax(fabs(a.y), fabs(a.z)));
    if (m == 0.0 || !isfinite(m))
        return m;              /* 0, inf or NaN (all components NaN) */
    double x = a.x / m, y = a.y / m, z = a.z / m;
    return m * sqrt(x * x + y * y + z * z);
}

double vec3_dist(vec3 a, vec3 b) { return vec3_norm(vec3_sub(a, b)); }

double vec3_segment_dist(vec3 p, vec3 a, vec3 b)
{
    vec3 e = vec3_sub(b, a), q = vec3_sub(p, a);
    double ee = vec3_dot(e, e), t = ee > 0 ? vec3_dot(q, e) / ee : 0;
    t = t < 0 ? 0 : t > 1 ? 1 : t;
    return vec3_norm(vec3_sub(q, vec3_scale(e, t)));
}

vec3 vec3_unit(vec3 a)
{
    double n = vec3_norm(a);
    if (n == 0.0)
        return vec3_make(0.0, 0.0, 0.0);
    return vec3_make(a.x / n, a.y / n, a.z / n);
}

/* ---------------------------------------------------------------- mat3 */

mat3 mat3_identity(void)
{
    mat3 r = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
    return r;
}

mat3 mat3_mul(mat3 a, mat3 b)
{
    mat3 r;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            r.m[i][j] = a.m[i][0] * b.m[0][j] + a.m[i][1] * b.m[1][j] + a.m[i][2] * b.m[2][j];
    return r;
}

mat3 mat3_transpose(mat3 a)
{
    mat3 r;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            r.m[i][j] = a.m[j][i];
    return r;
}

vec3 mat3_apply(mat3 a, vec3 v)
{
    return vec3_make(a.m[0][0] * v.x + a.m[0][1] * v.y + a.m[0][2] * v.z,
                     a.m[1][0] * v.x + a.m[1][1] * v.y + a.m[1][2] * v.z,
                     a.m[2][0] * v.x + a.m[2][1] * v.y + a.m[2][2] * v.z);
}

double mat3_det(mat3 a)
{
    return a.m[0][0] * (a.m[1][1] * a.m[2][2] - a.m[1][2] * a.m[2][1])
         - a.m[0][1] * (a.m[1][0] * a.m[2][2] - a.m[1][2] * a.m[2][0])
         + a.m[0][2] * (a.m[1][0] * a.m[2][1] - a.m[1][1] * a.m[2][0]);
}

mat3 mat3_from_rows(vec3 r0, vec3 r1, vec3 r2)
{
    mat3 r = {{{r0.x, r0.y, r0.z}, {r1.x, r1.y, r1.z}, {r2.x, r2.y, r2.z}}};
    return r;
}

mat3 mat3_from_cols(vec3 c0, vec3 c1, vec3 c2)
{
    mat3 r = {{{c0.x, c1.x, c2.x}, {c0.y, c1.y, c2.y}, {c0.z, c1.z, c2.z}}};
    return r;
}

vec3 mat3_row(mat3 a, int i) { return vec3_make(a.m[i][0], a.m[i][1], a.m[i][2]); }
vec3 mat3_col(mat3 a, int j) { return vec3_make(a.m[0][j], a.m[1][j], a.m[2][j]); }

mat3 mat3_rot_x(double angle)
{
    double c = cos(angle), s = sin(angle);
    mat3 r = {{{1, 0, 0}, {0, c, -s}, {0, s, c}}};
    return r;
}

mat3 mat3_rot_y(double angle)
{
    double c = cos(angle), s = sin(angle);
    mat3 r = {{{c, 0, s}, {0, 1, 0}, {-s, 0, c}}};
    return r;
}

mat3 mat3_rot_z(double angle)
{
    double c = cos(angle), s = sin(angle);
    mat3 r = {{{c, -s, 0}, {s, c, 0}, {0, 0, 1}}};
    return r;
}

/* Rodrigues: R = c I + s [n]x + (1 - c) n n^T, with 1 - c = 2 sin^2(angle/2)
 * so that small angles keep full relative precision. Zero axis: identity. */
mat3 mat3_axis_angle(vec3 axis, double angle)
{
    vec3 n = vec3_unit(axis);
    if (n.x == 0.0 && n.y == 0.0 && n.z == 0.0)
        return mat3_identity();
    double c = cos(angle), s = sin(angle), h = sin(0.5 * angle);
    double k = 2.0 * h * h;
    mat3 r = {{{c + k * n.x * n.x, k * n.x * n.y - s * n.z, k * n.x * n.z + s * n.y},
               {k * n.y * n.x + s * n.z, c + k * n.y * n.y, k * n.y * n.z - s * n.x},
               {k * n.z * n.x - s * n.y, k * n.z * n.y + s * n.x, c + k * n.z * n.z}}};
    return r;
}

/* ------------------------------------------------- symmetric Jacobi (n<=4) */

/* Cyclic Jacobi on the symmetric n x n matrix a (upper and lower triangle
 * kept in sync); v accumulates the rotations, so on return a is (nearly)
 * diagonal and the columns of v are its eigenvectors: a_in = v diag v^T. */
static void jacobi_sym(int n, double a[4][4], double v[4][4])
{
    double scale = 0.0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            v[i][j] = (i == j) ? 1.0 : 0.0;
            scale = fmax(scale, fabs(a[i][j]));
        }
    if (scale == 0.0 || !isfinite(scale))
        return;
    /* Off-diagonal entries below this are zero for every purpose (they
     * perturb eigenpairs by far less than DBL_EPSILON * |a|). */
    const double floor_abs = scale * DBL_EPSILON * DBL_EPSILON;
    for (int sweep = 0; sweep < 64; sweep++) {
        int rotated = 0;
        for (int p = 0; p < n - 1; p++)
            for (int q = p + 1; q < n; q++) {
                double apq = a[p][q];
                if (apq == 0.0)
                    continue;
                double g = 100.0 * fabs(apq);
                if (fabs(apq) <= floor_abs
                    || (fabs(a[p][p]) + g == fabs(a[p][p]) && fabs(a[q][q]) + g == fabs(a[q][q]))) {
                    a[p][q] = a[q][p] = 0.0;
                    continue;
                }
                /* Rotation in the (p, q) plane that zeroes a[p][q]
                 * (Golub & Van Loan, Alg. 8.4.1). */
                double theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                double t = (theta >= 0.0 ? 1.0 : -1.0) / (fabs(theta) + hypot(theta, 1.0));
                double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
                for (int k = 0; k < n; k++) {           /* a <- a J */
                    double akp = a[k][p], akq = a[k][q];
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for (int k = 0; k < n; k++) {           /* a <- J^T a */
                    double apk = a[p][k], aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                a[p][q] = a[q][p] = 0.0;
                for (int k = 0; k < n; k++) {           /* v <- v J */
                    double vkp = v[k][p], vkq = v[k][q];
                    v[k][p] = c * vkp - s * vkq;
                    v[k][q] = s * vkp + c * vkq;
                }
                rotated = 1;
            }
        if (!rotated)
            break;
    }
}

void mat3_sym_eigen(mat3 a, double values[3], mat3 *vecs)
{
    double w[4][4] = {{0}}, v[4][4];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            w[i][j] = 0.5 * (a.m[i][j] + a.m[j][i]);    /* symmetric part */
    jacobi_sym(3, w, v);
    int idx[3] = {0, 1, 2};
    for (int i = 0; i < 2; i++)                         /* sort descending */
        for (int j = i + 1; j < 3; j++)
            if (w[idx[j]][idx[j]] > w[idx[i]][idx[i]]) {
                int t = idx[i];
                idx[i] = idx[j];
                idx[j] = t;
            }
    mat3 r;
    for (int j = 0; j < 3; j++) {
        values[j] = w[idx[j]][idx[j]];
        for (int i = 0; i < 3; i++)
            r.m[i][j] = v[i][idx[j]];
    }
    if (mat3_det(r) < 0.0)                              /* right-handed */
        for (int i = 0; i < 3; i++)
            r.m[i][2] = -r.m[i][2];
    if (vecs)
        *vecs = r;
}

/* Nearest rotation in the Frobenius norm, i.e. the R in SO(3) maximising
 * trace(R^T a). With R = R(q), trace(R^T a) = q^T N q for Horn's (1987)
 * symmetric 4x4 matrix N built from a (Bar-Itzhack 2000), so R is the
 * rotation of the dominant eigenvector of N, found by the same Jacobi
 * iteration (no SVD). For det a > 0 this is the orthogonal polar factor of
 * a; unlike the polar factor it is still a rotation when det a <= 0. */
mat3 mat3_orthonormalize(mat3 a)
{
    double (*m)[3] = a.m;
    double n[4][4] = {
        {m[0][0] + m[1][1] + m[2][2], m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]},
        {m[2][1] - m[1][2], m[0][0] - m[1][1] - m[2][2], m[0][1] + m[1][0], m[0][2] + m[2][0]},
        {m[0][2] - m[2][0], m[0][1] + m[1][0], -m[0][0] + m[1][1] - m[2][2], m[1][2] + m[2][1]},
        {m[1][0] - m[0][1], m[0][2] + m[2][0], m[1][2] + m[2][1], -m[0][0] - m[1][1] + m[2][2]}};
    double v[4][4];
    jacobi_sym(4, n, v);
    int best = 0;
    for (int k = 1; k < 4; k++)
        if (n[k][k] > n[best][best])
            best = k;
    quat q = {v[0][best], v[1][best], v[2][best], v[3][best]};
    return quat_to_mat3(quat_normalize(q));
}

double mat3_rotation_error(mat3 a)
{
    mat3 g = mat3_mul(mat3_transpose(a), a);
    double e = fabs(mat3_det(a) - 1.0);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            e = fmax(e, fabs(g.m[i][j] - (i == j ? 1.0 : 0.0)));
    return e;
}

/* ---------------------------------------------------------------- quat */

quat quat_identity(void)
{
    quat q = {1.0, 0.0, 0.0, 0.0};
    return q;
}

quat quat_mul(quat a, quat b)
{
    quat r = {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
              a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
              a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
              a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
    return r;
}

quat quat_conj(quat q)
{
    quat r = {q.w, -q.x, -q.y, -q.z};
    return r;
}

/* The zero quaternion (no direction) normalises to the identity. */
quat quat_normalize(quat q)
{
    double m = fmax(fmax(fabs(q.w), fabs(q.x)), fmax(fabs(q.y), fabs(q.z)));
    if (m == 0.0)
        return quat_identity();
    double w = q.w / m, x = q.x / m, y = q.y / m, z = q.z / m;
    double n = sqrt(w * w + x * x + y * y + z * z);
    quat r = {w / n, x / n, y / n, z / n};
    return r;
}

quat quat_from_axis_angle(vec3 axis, double angle)
{
    vec3 n = vec3_unit(axis);
    if (n.x == 0.0 && n.y == 0.0 && n.z == 0.0)
        return quat_identity();
    double s = sin(0.5 * angle);
    quat q = {cos(0.5 * angle), s * n.x, s * n.y, s * n.z};
    return q;
}

/* v' = v + 2w (u x v) + 2 u x (u x v) for unit q = (w, u). */
vec3 quat_rotate(quat q, vec3 v)
{
    vec3 u = vec3_make(q.x, q.y, q.z);
    vec3 t = vec3_scale(vec3_cross(u, v), 2.0);
    return vec3_add(vec3_axpy(q.w, t, v), vec3_cross(u, t));
}

/* Homogeneous form (s = 2/|q|^2): a rotation for any nonzero q. */
mat3 quat_to_mat3(quat q)
{
    double n2 = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
    if (n2 == 0.0)
        return mat3_identity();
    double s = 2.0 / n2;
    double xx = s * q.x * q.x, yy = s * q.y * q.y, zz = s * q.z * q.z;
    double xy = s * q.x * q.y, xz = s * q.x * q.z, yz = s * q.y * q.z;
    double wx = s * q.w * q.x, wy = s * q.w * q.y, wz = s * q.w * q.z;
    mat3 r = {{{1.0 - (yy + zz), xy - wz, xz + wy},
               {xy + wz, 1.0 - (xx + zz), yz - wx},
               {xz - wy, yz + wx, 1.0 - (xx + yy)}}};
    return r;
}

/* Shepperd (1978): take the square root of whichever of 4w^2, 4x^2, 4y^2,
 * 4z^2 is largest (never below 1 for a rotation), the other components
 * from sums/differences of off-diagonal pairs divided by it. */
quat quat_from_mat3(mat3 r)
{
    double (*m)[3] = r.m;
    double tr = m[0][0] + m[1][1] + m[2][2];
    quat q;
    if (tr >= m[0][0] && tr >= m[1][1] && tr >= m[2][2]) {
        double s = 2.0 * sqrt(fmax(1.0 + tr, 0.0));     /* 4w */
        q.w = 0.25 * s;
        q.x = (m[2][1] - m[1][2]) / s;
        q.y = (m[0][2] - m[2][0]) / s;
        q.z = (m[1][0] - m[0][1]) / s;
    } else if (m[0][0] >= m[1][1] && m[0][0] >= m[2][2]) {
        double s = 2.0 * sqrt(fmax(1.0 + 2.0 * m[0][0] - tr, 0.0));   /* 4x */
        q.w = (m[2][1] - m[1][2]) / s;
        q.x = 0.25 * s;
        q.y = (m[0][1] + m[1][0]) / s;
        q.z = (m[0][2] + m[2][0]) / s;
    } else if (m[1][1] >= m[2][2]) {
        double s = 2.0 * sqrt(fmax(1.0 + 2.0 * m[1][1] - tr, 0.0));   /* 4y */
        q.w = (m[0][2] - m[2][0]) / s;
        q.x = (m[0][1] + m[1][0]) / s;
        q.y = 0.25 * s;
        q.z = (m[1][2] + m[2][1]) / s;
    } else {
        double s = 2.0 * sqrt(fmax(1.0 + 2.0 * m[2][2] - tr, 0.0));   /* 4z */
        q.w = (m[1][0] - m[0][1]) / s;
        q.x = (m[0][2] + m[2][0]) / s;
        q.y = (m[1][2] + m[2][1]) / s;
        q.z = 0.25 * s;
    }
    if (!(q.w == q.w && q.x == q.x && q.y == q.y && q.z == q.z))
        return quat_identity();                         /* s == 0 or NaN input */
    if (q.w < 0.0) {
        q.w = -q.w;
        q.x = -q.x;
        q.y = -q.y;
        q.z = -q.z;
    }
    return quat_normalize(q);
}

/* --------------------------------------------------------------- xform */

xform xform_identity(void)
{
    xform a = {{{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}}};
    return a;
}

xform xform_make(mat3 r, vec3 t)
{
    xform a = {{{r.m[0][0], r.m[0][1], r.m[0][2], t.x},
                {r.m[1][0], r.m[1][1], r.m[1][2], t.y},
                {r.m[2][0], r.m[2][1], r.m[2][2], t.z},
                {0.0, 0.0, 0.0, 1.0}}};
    return a;
}

mat3 xform_rot(xform a)
{
    mat3 r;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            r.m[i][j] = a.m[i][j];
    return r;
}

vec3 xform_trans(xform a) { return vec3_make(a.m[0][3], a.m[1][3], a.m[2][3]); }

/* Full 4x4 product, so a non-rigid last row is carried along faithfully. */
xform xform_mul(xform a, xform b)
{
    xform r;
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) {
            double s = 0.0;
            for (int k = 0; k < 4; k++)
                s += a.m[i][k] * b.m[k][j];
            r.m[i][j] = s;
        }
    return r;
}

/* [R t]^-1 = [R^T  -R^T t]. */
xform xform_inverse(xform a)
{
    mat3 rt = mat3_transpose(xform_rot(a));
    return xform_make(rt, vec3_scale(mat3_apply(rt, xform_trans(a)), -1.0));
}

vec3 xform_point(xform a, vec3 p)
{
    return vec3_add(mat3_apply(xform_rot(a), p), xform_trans(a));
}

vec3 xform_vector(xform a, vec3 v) { return mat3_apply(xform_rot(a), v); }

void xform_to_array(xform a, double out[16])
{
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++)
            out[4 * i + j] = a.m[i][j];
}

xform xform_from_array(const double in[16])
{
    xform a;
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++)
            a.m[i][j] = in[4 * i + j];
    return a;
}

double xform_rigid_error(xform a)
{
    double e = mat3_rotation_error(xform_rot(a));
    for (int j = 0; j < 4; j++)
        e = fmax(e, fabs(a.m[3][j] - (j == 3 ? 1.0 : 0.0)));
    return e;
}

/* --------------------------------------------------------------- Euler */

/* eq. 3.36: R = Rx(alpha) Ry(beta) Rz(gamma), i.e.
 *   [ cb cg            -cb sg             sb    ]
 *   [ ca sg + sa sb cg  ca cg - sa sb sg  -sa cb ]
 *   [ sa sg - ca sb cg  sa cg + ca sb sg   ca cb ] */
mat3 euler_to_mat3(euler_xyz e)
{
    return mat3_mul(mat3_rot_x(e.alpha), mat3_mul(mat3_rot_y(e.beta), mat3_rot_z(e.gamma)));
}

/* eq. 3.37: beta = asin R(1,3), alpha = -atan(R(2,3)/R(3,3)),
 * gamma = -atan(R(1,2)/R(1,1)), evaluated stably: beta = atan2(R(1,3),
 * cos beta) with cos beta = hypot(R(1,1), R(1,2)), alpha = atan2(-R(2,3),
 * R(3,3)), and gamma from Rx(alpha)^T R = Ry(beta) Rz(gamma), whose row 2 is
 * (sin gamma, cos gamma, 0). Taking gamma after removing alpha keeps the
 * product exact to round-off even close to the gimbal lock.
 * eq. 3.38-3.39 (R(1,3) = +-1, cos beta = 0): only alpha + gamma (beta =
 * +pi/2) or gamma - alpha (beta = -pi/2) is defined; we set alpha = 0 and
 * gamma = atan2(R(2,1), R(2,2)) carries it (the thesis puts it in alpha;
 * geom.h fixes alpha = 0). "= +-1" means cos beta <= 16 eps, below which
 * the matrix cannot tell beta from +-pi/2 anyway. */
euler_xyz euler_from_mat3(mat3 r)
{
    double (*m)[3] = r.m;
    euler_xyz e;
    double cb = hypot(m[1][2], m[2][2]);
    if (cb <= 16.0 * DBL_EPSILON) {
        e.alpha = 0.0;
        e.beta = m[0][2] >= 0.0 ? 0.5 * GEOM_PI : -0.5 * GEOM_PI;
        e.gamma = atan2(m[1][0], m[1][1]);
        return e;
    }
    e.alpha = atan2(-m[1][2], m[2][2]);
    e.beta = atan2(m[0][2], hypot(m[0][0], m[0][1]));
    double ca = cos(e.alpha), sa = sin(e.alpha);
    e.gamma = atan2(ca * m[1][0] + sa * m[2][0], ca * m[1][1] + sa * m[2][1]);
    return e;
}

/* eq. 3.40: angdist(R1, R2) = arccos((trace(R1^T R2) - 1) / 2). acos loses
 * half the digits near 0 and pi, so evaluate the same angle theta of
 * Q = R1^T R2 as atan2(sin theta, cos theta) with sin theta = |axial vector
 * of (Q - Q^T)| / 2 and cos theta = (trace Q - 1) / 2: both are accurate to
 * round-off, the result lies in [0, pi] since sin theta >= 0. */
double rot_angdist(mat3 r1, mat3 r2)
{
    mat3 q = mat3_mul(mat3_transpose(r1), r2);
    vec3 ax = vec3_make(q.m[2][1] - q.m[1][2], q.m[0][2] - q.m[2][0], q.m[1][0] - q.m[0][1]);
    double s = 0.5 * vec3_norm(ax);
    double c = 0.5 * (q.m[0][0] + q.m[1][1] + q.m[2][2] - 1.0);
    return atan2(s, c);
}

double deg_from_rad(double r) { return r * (180.0 / GEOM_PI); }
double rad_from_deg(double d) { return d * (GEOM_PI / 180.0); }
