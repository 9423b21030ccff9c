/* Geometry: 3-vectors, 3x3 matrices (row-major), unit quaternions, rigid
 * transforms as 4x4 row-major matrices, symmetric 3x3 eigen-decomposition,
 * Euler angles R = Rx(alpha) Ry(beta) Rz(gamma) (thesis eq. 3.36-3.39) and
 * angular distance (eq. 3.40). Plain value types, no allocation. */
#ifndef SADDLE_GEOM_H
#define SADDLE_GEOM_H

typedef struct { double x, y, z; } vec3;
typedef struct { double m[3][3]; } mat3;            /* m[row][col] */
typedef struct { double w, x, y, z; } quat;         /* w + xi + yj + zk */
typedef struct { double m[4][4]; } xform;           /* rigid: [R t; 0 0 0 1] */

vec3 vec3_make(double x, double y, double z);
vec3 vec3_add(vec3 a, vec3 b);
vec3 vec3_sub(vec3 a, vec3 b);
vec3 vec3_scale(vec3 a, double s);
vec3 vec3_axpy(double s, vec3 a, vec3 b);           /* s*a + b */
double vec3_dot(vec3 a, vec3 b);
vec3 vec3_cross(vec3 a, vec3 b);
double vec3_norm(vec3 a);
double vec3_dist(vec3 a, vec3 b);
double vec3_segment_dist(vec3 p, vec3 a, vec3 b);   /* from p to the segment a-b */
vec3 vec3_unit(vec3 a);                             /* zero stays zero */

mat3 mat3_identity(void);
mat3 mat3_mul(mat3 a, mat3 b);
mat3 mat3_transpose(mat3 a);
vec3 mat3_apply(mat3 a, vec3 v);
double mat3_det(mat3 a);
mat3 mat3_from_rows(vec3 r0, vec3 r1, vec3 r2);
mat3 mat3_from_cols(vec3 c0, vec3 c1, vec3 c2);
vec3 mat3_row(mat3 a, int i);
vec3 mat3_col(mat3 a, int j);
mat3 mat3_rot_x(double angle);                      /* radians */
mat3 mat3_rot_y(double angle);
mat3 mat3_rot_z(double angle);
mat3 mat3_axis_angle(vec3 axis, double angle);      /* axis need not be unit */
/* Nearest rotation (polar decomposition via SVD-free iteration); for
 * cleaning up accumulated round-off. */
mat3 mat3_orthonormalize(mat3 a);
/* max |R^T R - I| and |det R - 1|: how far a from a rotation. */
double mat3_rotation_error(mat3 a);

quat quat_identity(void);
quat quat_mul(quat a, quat b);
quat quat_conj(quat q);
quat quat_normalize(quat q);
quat quat_from_axis_angle(vec3 axis, double angle);
vec3 quat_rotate(quat q, vec3 v);
mat3 quat_to_mat3(quat q);
quat quat_from_mat3(mat3 r);                        /* Shepperd's method, w >= 0 */

xform xform_identity(void);
xform xform_make(mat3 r, vec3 t);
mat3 xform_rot(xform a);
vec3 xform_trans(xform a);
xform xform_mul(xform a, xform b);                  /* a*b: apply b first */
xform xform_inverse(xform a);                       /* rigid inverse */
vec3 xform_point(xform a, vec3 p);
vec3 xform_vector(xform a, vec3 v);                 /* rotation only */
void xform_to_array(xform a, double out[16]);       /* row-major */
xform xform_from_array(const double in[16]);
/* Largest deviation from a rigid transform: rotation error and the last
 * row's distance from (0 0 0 1). */
double xform_rigid_error(xform a);

/* Symmetric 3x3 eigen-decomposition (Jacobi): values sorted descending,
 * vecs columns are the unit eigenvectors, right-handed (det = +1). */
void mat3_sym_eigen(mat3 a, double values[3], mat3 *vecs);

/* Euler angles, R = Rx(a) Ry(b) Rz(g) (eq. 3.36). Extraction (eq. 3.37-3.39)
 * gives b in [-pi/2, pi/2]; at the gimbal cases R(1,3) = +-1 (b = +-pi/2)
 * a is set to 0 and g carries the whole remaining rotation. */
typedef struct { double alpha, beta, gamma; } euler_xyz;
mat3 euler_to_mat3(euler_xyz e);
euler_xyz euler_from_mat3(mat3 r);

/* Angular distance between rotations (eq. 3.40): the angle of R1^T R2, in
 * radians in [0, pi], computed robustly near 0 and pi (not with a bare acos). */
double rot_angdist(mat3 r1, mat3 r2);

double deg_from_rad(double r);
double rad_from_deg(double d);

#endif
