/* Shadow-ray set-up (reshadow.shadows.caster) and sub-pixel receiver
 * points (reshadow.shadows.antialias). */
#include "native.h"

/* shadow_rays(p, idx, origin, target, direction, nrm, off, rel, absolute,
 *             graze, o, d, t):
 * float32 rays from points p[idx[i]] (p (m, 3); idx (n,) int64, or (0,):
 * the n = m points in order) towards one light sample. target (3,)
 * is a point light's position, or direction (3,) the way to a directional
 * light (target then NaN). Origins are taken relative to origin (the
 * caster's local frame) and pushed off the receiver by
 * rel * |p|_inf + absolute (or off[idx[i]] where larger), along the
 * normal turned to the light when nrm[idx[i]] is finite, else along the
 * ray (nrm (m, 3) and off (m,), indexed as p, or empty: none); a light
 * within graze (cosine) of the receiver's plane counts as on the normal's
 * side (the side the camera sees). A ray to a point light aims from the pushed origin at the light
 * itself and stops short of it by twice the push. t <= 0 marks a ray not
 * to cast (the light at the point). */
PyObject *k_shadow_rays(PyObject *self, PyObject *args)
{
    static const char *fn = "shadow_rays";
    PyObject *ob[10];
    double rel, absolute, graze;
    Arr a[10] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOOOdddOOO:shadow_rays", &ob[0], &ob[9],
                          &ob[1], &ob[2], &ob[3], &ob[4], &ob[5], &rel,
                          &absolute, &graze, &ob[6], &ob[7], &ob[8]))
        return NULL;
    const Py_ssize_t sp[] = {ANY, 3}, s3[] = {3}, s1[] = {ANY};
    if (arr_get(ob[0], fn, "p", E_F64, 0, 2, sp, &a[0]) < 0 ||
        arr_get(ob[9], fn, "idx", E_I64, 0, 1, s1, &a[9]) < 0)
        goto done;
    const Py_ssize_t m = LEN(a[0], 0);
    const int64_t *idx = LEN(a[9], 0) ? DATA(a[9], int64_t) : NULL;
    Py_ssize_t n = idx ? LEN(a[9], 0) : m;
    const Py_ssize_t sn[] = {n}, sn3[] = {n, 3};
    if (arr_get(ob[1], fn, "origin", E_F64, 0, 1, s3, &a[1]) < 0 ||
        arr_get(ob[2], fn, "target", E_F64, 0, 1, s3, &a[2]) < 0 ||
        arr_get(ob[3], fn, "direction", E_F64, 0, 1, s3, &a[3]) < 0 ||
        arr_get(ob[4], fn, "nrm", E_F64, 0, 2, sp, &a[4]) < 0 ||
        arr_get(ob[5], fn, "off", E_F64, 0, 1, s1, &a[5]) < 0 ||
        arr_get(ob[6], fn, "o", E_F32, 1, 2, sn3, &a[6]) < 0 ||
        arr_get(ob[7], fn, "d", E_F32, 1, 2, sn3, &a[7]) < 0 ||
        arr_get(ob[8], fn, "t", E_F32, 1, 1, sn, &a[8]) < 0)
        goto done;
    /* nrm and off: one entry per point, or none at all */
    if (LEN(a[4], 0) != 0 && arr_dim(&a[4], fn, "nrm", 0, m) < 0)
        goto done;
    if (LEN(a[5], 0) != 0 && arr_dim(&a[5], fn, "off", 0, m) < 0)
        goto done;
    int bad = 0;
    if (idx)
        for (Py_ssize_t i = 0; i < n; i++)
            bad |= idx[i] < 0 || idx[i] >= m;
    if (bad) {
        index_error(fn, "idx");
        goto done;
    }
    const double *p = DATA(a[0], double), *org = DATA(a[1], double);
    const double *tg = DATA(a[2], double), *dv = DATA(a[3], double);
    const double *nrm = DATA(a[4], double), *off = DATA(a[5], double);
    float *o = DATA(a[6], float), *d = DATA(a[7], float);
    float *t = DATA(a[8], float);
    const int has_nrm = LEN(a[4], 0) != 0, has_off = LEN(a[5], 0) != 0;
    const int directional = !isfinite(tg[0]);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (n > PAR_MIN)
    for (Py_ssize_t i = 0; i < n; i++) {
        const Py_ssize_t q = idx ? idx[i] : i;
        const double *pi = p + 3 * q;
        double lx = pi[0] - org[0], ly = pi[1] - org[1], lz = pi[2] - org[2];
        double eps =
            rel * pymax(pymax(fabs(lx), fabs(ly)), fabs(lz)) + absolute;
        if (has_off && isfinite(off[q]) && off[q] > eps)
            eps = off[q];
        double dist = INFINITY, dx, dy, dz;
        if (directional) {
            dx = dv[0];
            dy = dv[1];
            dz = dv[2];
        } else {
            dx = tg[0] - pi[0];
            dy = tg[1] - pi[1];
            dz = tg[2] - pi[2];
            dist = sqrt(dx * dx + dy * dy + dz * dz);
            if (dist > 0) {
                dx /= dist;
                dy /= dist;
                dz /= dist;
            }
        }
        double sx = dx, sy = dy, sz = dz;
        if (has_nrm && isfinite(nrm[3 * q])) {
            const double *ni = nrm + 3 * q;
            double side = ni[0] * dx + ni[1] * dy + ni[2] * dz;
            double sg = side < -graze ? -1.0 : 1.0;
            sx = sg * ni[0];
            sy = sg * ni[1];
            sz = sg * ni[2];
        }
        double ox = lx + eps * sx, oy = ly + eps * sy, oz = lz + eps * sz;
        o[3 * i] = (float)ox;
        o[3 * i + 1] = (float)oy;
        o[3 * i + 2] = (float)oz;
        if (directional) {
            d[3 * i] = (float)dx;
            d[3 * i + 1] = (float)dy;
            d[3 * i + 2] = (float)dz;
            t[i] = INFINITY;
            continue;
        }
        /* Aim from the pushed origin: the ray then ends at the light, not
         * beside it (a light at a caster vertex would otherwise be missed
         * or hit by the push's sideways shift) */
        double ex = tg[0] - org[0] - ox;
        double ey = tg[1] - org[1] - oy;
        double ez = tg[2] - org[2] - oz;
        double de = sqrt(ex * ex + ey * ey + ez * ez);
        if (de > 0) {
            d[3 * i] = (float)(ex / de);
            d[3 * i + 1] = (float)(ey / de);
            d[3 * i + 2] = (float)(ez / de);
        } else {
            d[3 * i] = (float)dx;
            d[3 * i + 1] = (float)dy;
            d[3 * i + 2] = (float)dz;
        }
        double tm = de - 2.0 * eps;
        t[i] = (dist > 0 && tm > 0) ? (float)tm : -1.0f;
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 10);
    return ret;
}

/* jitter_points(flat, o, d, centre, nrm, kmax, out): receiver sub-sample
 * points on their pixel's tangent plane, (n, 3) each. The ray (o, d) meets
 * the plane (centre, nrm) at q; q is kept when it lies within kmax times
 * |flat - centre| of the centre (flat: the sub-sample at the pixel's
 * depth), else flat is. */
PyObject *k_jitter_points(PyObject *self, PyObject *args)
{
    static const char *fn = "jitter_points";
    PyObject *ob[6];
    double kmax;
    Arr a[6] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOdO:jitter_points", &ob[0], &ob[1],
                          &ob[2], &ob[3], &ob[4], &kmax, &ob[5]))
        return NULL;
    const Py_ssize_t sp[] = {ANY, 3};
    if (arr_get(ob[0], fn, "flat", E_F64, 0, 2, sp, &a[0]) < 0)
        goto done;
    Py_ssize_t n = LEN(a[0], 0);
    const Py_ssize_t sn3[] = {n, 3};
    if (arr_get(ob[1], fn, "o", E_F64, 0, 2, sn3, &a[1]) < 0 ||
        arr_get(ob[2], fn, "d", E_F64, 0, 2, sn3, &a[2]) < 0 ||
        arr_get(ob[3], fn, "centre", E_F64, 0, 2, sn3, &a[3]) < 0 ||
        arr_get(ob[4], fn, "nrm", E_F64, 0, 2, sn3, &a[4]) < 0 ||
        arr_get(ob[5], fn, "out", E_F64, 1, 2, sn3, &a[5]) < 0)
        goto done;
    const double *flat = DATA(a[0], double), *o = DATA(a[1], double);
    const double *d = DATA(a[2], double), *ce = DATA(a[3], double);
    const double *nr = DATA(a[4], double);
    double *out = DATA(a[5], double);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (n > PAR_MIN)
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *fi = flat + 3 * i, *oi = o + 3 * i, *di = d + 3 * i;
        const double *ci = ce + 3 * i, *ni = nr + 3 * i;
        double nd = ni[0] * di[0] + ni[1] * di[1] + ni[2] * di[2];
        double nc = 0.0;
        for (int k = 0; k < 3; k++)
            nc += ni[k] * (ci[k] - oi[k]);
        double t = nd != 0.0 ? nc / nd : NAN;
        double r2 = 0.0, f2 = 0.0;
        for (int k = 0; k < 3; k++) {
            double q = oi[k] + t * di[k];
            double dq = q - ci[k], df = fi[k] - ci[k];
            r2 += dq * dq;
            f2 += df * df;
        }
        /* NaN (no depth, no normal, a ray in the plane) fails the test */
        int keep = sqrt(r2) <= kmax * sqrt(f2);
        for (int k = 0; k < 3; k++)
            out[3 * i + k] = keep ? oi[k] + t * di[k] : fi[k];
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 6);
    return ret;
}
