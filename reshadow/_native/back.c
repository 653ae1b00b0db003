/* Back completion of reshadow.surface.back in two passes over the used
 * vertices: where each vertex's twin goes (back_rays), and the twins, back
 * faces and silhouette stitches (back_faces). */
#include "native.h"

#include <stdlib.h>

/* back_rays(vertices, front, fseg, nseg, c, k0, ku, kv, planes, zs,
 * centres) -> (used, vseg, d, zb): the vertices the faces `front` (F, 3)
 * int64 use, ascending, with the segment of each (fseg (F,) int64: the
 * face's; segments 1 .. nseg never share a vertex), the unit direction of
 * each vertex's own pixel ray (the camera's camera-to-NDC matrix c (4, 4)
 * and the affine direction's k0, ku, kv, as Camera.ndc_rays), and the
 * mirror's planar depth zb for it: twice the depth where its ray meets its
 * segment's silhouette (the plane planes[s] = (n, offset), or the deepest
 * silhouette depth zs[s] where the ray runs within 1e-3 of the plane or no
 * plane was fitted; the mirror centre centres[s]'s projection on the ray
 * where that centre is finite) less its own depth. The ray's point is the
 * vertex itself: the depth on a line does not depend on which of its
 * points starts it. Returns bytearrays: used int64, vseg int64, d (n, 3)
 * and zb (n,) float64. */
PyObject *k_back_rays(PyObject *self, PyObject *args)
{
    static const char *fn = "back_rays";
    PyObject *o[11];
    Py_ssize_t nseg;
    Arr a[10] = {0};
    PyObject *ret = NULL, *bu = NULL, *bs = NULL, *bd = NULL, *bz = NULL;
    int64_t *mark = NULL;
    if (!PyArg_ParseTuple(args, "OOOnOOOOOOO:back_rays", &o[0], &o[1], &o[2],
                          &nseg, &o[3], &o[4], &o[5], &o[6], &o[7], &o[8],
                          &o[9]))
        return NULL;
    const Py_ssize_t sv[] = {ANY, 3}, s44[] = {4, 4}, s3[] = {3};
    const Py_ssize_t sp[] = {nseg + 1, 4}, sz[] = {nseg + 1};
    const Py_ssize_t sc[] = {nseg + 1, 3};
    if (arr_get(o[0], fn, "vertices", E_F64, 0, 2, sv, &a[0]) < 0 ||
        arr_get(o[1], fn, "front", E_I64, 0, 2, sv, &a[1]) < 0)
        goto done;
    Py_ssize_t nv = LEN(a[0], 0), nf = LEN(a[1], 0);
    const Py_ssize_t sf[] = {nf};
    if (arr_get(o[2], fn, "fseg", E_I64, 0, 1, sf, &a[2]) < 0 ||
        arr_get(o[3], fn, "c", E_F64, 0, 2, s44, &a[3]) < 0 ||
        arr_get(o[4], fn, "k0", E_F64, 0, 1, s3, &a[4]) < 0 ||
        arr_get(o[5], fn, "ku", E_F64, 0, 1, s3, &a[5]) < 0 ||
        arr_get(o[6], fn, "kv", E_F64, 0, 1, s3, &a[6]) < 0 ||
        arr_get(o[7], fn, "planes", E_F64, 0, 2, sp, &a[7]) < 0 ||
        arr_get(o[8], fn, "zs", E_F64, 0, 1, sz, &a[8]) < 0 ||
        arr_get(o[9], fn, "centres", E_F64, 0, 2, sc, &a[9]) < 0)
        goto done;
    const double *v = DATA(a[0], double);
    const int64_t *front = DATA(a[1], int64_t), *fseg = DATA(a[2], int64_t);
    const double *c = DATA(a[3], double), *k0 = DATA(a[4], double);
    const double *ku = DATA(a[5], double), *kv = DATA(a[6], double);
    const double *planes = DATA(a[7], double), *zs = DATA(a[8], double);
    const double *cen = DATA(a[9], double);
    mark = calloc(nv > 0 ? nv : 1, sizeof *mark);
    if (mark == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    int bad = 0;
    Py_ssize_t n = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t f = 0; f < nf && !bad; f++) {
        int64_t s = fseg[f];
        if (s < 1 || s > nseg) {
            bad = 1;
            break;
        }
        for (int k = 0; k < 3; k++) {
            int64_t i = front[3 * f + k];
            if (i < 0 || i >= nv) {
                bad = 1;
                break;
            }
            mark[i] = s;
        }
    }
    if (!bad)
        for (Py_ssize_t i = 0; i < nv; i++)
            n += mark[i] > 0;
    Py_END_ALLOW_THREADS
    if (bad) {
        index_error(fn, "front`/`fseg");
        goto done;
    }
    bu = PyByteArray_FromStringAndSize(NULL, n * (Py_ssize_t)sizeof(int64_t));
    bs = PyByteArray_FromStringAndSize(NULL, n * (Py_ssize_t)sizeof(int64_t));
    bd = PyByteArray_FromStringAndSize(NULL, 3 * n * (Py_ssize_t)sizeof(double));
    bz = PyByteArray_FromStringAndSize(NULL, n * (Py_ssize_t)sizeof(double));
    if (bu == NULL || bs == NULL || bd == NULL || bz == NULL)
        goto done;
    int64_t *used = (int64_t *)PyByteArray_AS_STRING(bu);
    int64_t *vseg = (int64_t *)PyByteArray_AS_STRING(bs);
    double *dir = (double *)PyByteArray_AS_STRING(bd);
    double *zb = (double *)PyByteArray_AS_STRING(bz);
    Py_BEGIN_ALLOW_THREADS
    Py_ssize_t j = 0;
    for (Py_ssize_t i = 0; i < nv; i++) {
        if (mark[i] > 0) {
            used[j] = i;
            vseg[j] = mark[i];
            j++;
        }
    }
    const double *wc = c + 3; /* column 3: W, read with stride 4 below */
#pragma omp parallel for schedule(static) if (n > PAR_MIN)
    for (Py_ssize_t m = 0; m < n; m++) {
        const double *p = v + 3 * used[m];
        /* Its NDC position (Camera.project), then its pixel ray's
         * direction (Camera.ndc_rays): affine in NDC, towards +W */
        double hx = p[0] * c[0] + p[1] * c[4] + p[2] * c[8] + c[12];
        double hy = p[0] * c[1] + p[1] * c[5] + p[2] * c[9] + c[13];
        double hw = p[0] * c[3] + p[1] * c[7] + p[2] * c[11] + c[15];
        double u = hx / hw, w = hy / hw;
        double dx = k0[0] + u * ku[0] + w * kv[0];
        double dy = k0[1] + u * ku[1] + w * kv[1];
        double dz = k0[2] + u * ku[2] + w * kv[2];
        double fr = dx * wc[0] + dy * wc[4] + dz * wc[8];
        double sn = copysign(sqrt(dx * dx + dy * dy + dz * dz), fr);
        double d[3] = {dx / sn, dy / sn, dz / sn};
        for (int k = 0; k < 3; k++)
            dir[3 * m + k] = d[k];
        int64_t s = vseg[m];
        const double *pl = planes + 4 * s, *ce = cen + 3 * s;
        double zsil;
        if (isfinite(ce[0]) && isfinite(ce[1]) && isfinite(ce[2])) {
            /* Pinhole: the mirror centre's projection on the ray */
            double t = (ce[0] - p[0]) * d[0] + (ce[1] - p[1]) * d[1] +
                       (ce[2] - p[2]) * d[2];
            zsil = p[2] + t * d[2];
        } else {
            double nd = pl[0] * d[0] + pl[1] * d[1] + pl[2] * d[2];
            double ts = (pl[3] - (pl[0] * p[0] + pl[1] * p[1] + pl[2] * p[2])) / nd;
            zsil = p[2] + ts * d[2];
            if (!isfinite(zsil) || fabs(nd) < 1e-3)
                zsil = zs[s];
        }
        zb[m] = 2.0 * zsil - p[2];
    }
    Py_END_ALLOW_THREADS
    ret = Py_BuildValue("(OOOO)", bu, bs, bd, bz);
done:
    Py_XDECREF(bu);
    Py_XDECREF(bs);
    Py_XDECREF(bd);
    Py_XDECREF(bz);
    free(mark);
    arr_release(a, 10);
    return ret;
}

/* back_faces(vertices, used, d, zb, zlim, front, edges, move_rel, rel) ->
 * (twins, faces): used (n,) ascending vertex ids with their rays' unit
 * directions d (n, 3), twin planar depths zb (n,) and depth limits zlim
 * (n,). Each twin is its vertex moved along its ray to zb clamped to [its
 * depth, max(zlim, its depth)] (left in place if that is not finite); a
 * vertex that moves by no more than move_rel * max |coordinate| is its own
 * twin, the others are appended after the V vertices in order. Faces: each
 * front face (F, 3) reversed on the twins (dropped where all three are
 * their own twins: the front face itself, reversed), then the quads (b, a,
 * a'), (b, a', b') of each silhouette edge (a, b) of `edges` (E, 2); faces
 * failing the degeneracy test of rel are dropped. Returns bytearrays: the
 * twins (k, 3) float64 and the faces (m, 3) int32. */
PyObject *k_back_faces(PyObject *self, PyObject *args)
{
    static const char *fn = "back_faces";
    PyObject *o[7];
    double move_rel, rel;
    Arr a[7] = {0};
    PyObject *ret = NULL, *bq = NULL, *bf = NULL;
    int64_t *tid = NULL, *cand = NULL;
    double *q = NULL;
    unsigned char *keep = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOOOdd:back_faces", &o[0], &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6], &move_rel, &rel))
        return NULL;
    const Py_ssize_t sv[] = {ANY, 3}, s1[] = {ANY}, se[] = {ANY, 2};
    if (arr_get(o[0], fn, "vertices", E_F64, 0, 2, sv, &a[0]) < 0 ||
        arr_get(o[1], fn, "used", E_I64, 0, 1, s1, &a[1]) < 0)
        goto done;
    Py_ssize_t nv = LEN(a[0], 0), n = LEN(a[1], 0);
    const Py_ssize_t sn[] = {n}, sn3[] = {n, 3};
    if (arr_get(o[2], fn, "d", E_F64, 0, 2, sn3, &a[2]) < 0 ||
        arr_get(o[3], fn, "zb", E_F64, 0, 1, sn, &a[3]) < 0 ||
        arr_get(o[4], fn, "zlim", E_F64, 0, 1, sn, &a[4]) < 0 ||
        arr_get(o[5], fn, "front", E_I64, 0, 2, sv, &a[5]) < 0 ||
        arr_get(o[6], fn, "edges", E_I64, 0, 2, se, &a[6]) < 0)
        goto done;
    const double *v = DATA(a[0], double), *d = DATA(a[2], double);
    const double *zb = DATA(a[3], double), *zlim = DATA(a[4], double);
    const int64_t *used = DATA(a[1], int64_t), *front = DATA(a[5], int64_t);
    const int64_t *edges = DATA(a[6], int64_t);
    Py_ssize_t nf = LEN(a[5], 0), ne = LEN(a[6], 0);
    tid = malloc((nv > 0 ? nv : 1) * sizeof *tid);
    q = malloc((n > 0 ? 3 * n : 1) * sizeof *q);
    cand = malloc((nf + 2 * ne > 0 ? 3 * (nf + 2 * ne) : 1) * sizeof *cand);
    keep = malloc(nf + 2 * ne > 0 ? nf + 2 * ne : 1);
    if (tid == NULL || q == NULL || cand == NULL || keep == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    int bad = 0;
    Py_ssize_t nq = 0, nc = 0, nk = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < nv; i++)
        tid[i] = -1;
    for (Py_ssize_t m = 0; m < n && !bad; m++) {
        int64_t i = used[m];
        if (i < 0 || i >= nv) {
            bad = 1;
            break;
        }
        const double *p = v + 3 * i, *dm = d + 3 * m;
        double lim = pymax(zlim[m], p[2]);
        /* np.clip(zb, p_z, lim): NaN stays NaN */
        double z = zb[m];
        z = z < p[2] ? p[2] : z;
        z = z > lim ? lim : z;
        double s = (z - p[2]) / dm[2];
        double t[3];
        for (int k = 0; k < 3; k++)
            t[k] = p[k] + dm[k] * s;
        if (!(isfinite(t[0]) && isfinite(t[1]) && isfinite(t[2])))
            for (int k = 0; k < 3; k++)
                t[k] = p[k];
        double big = pymax(pymax(fabs(p[0]), fabs(p[1])), fabs(p[2]));
        /* A move within rounding of the plane fit is no move (a flat
         * object): front and back then share the vertex, no slit */
        if (z - p[2] > move_rel * big) {
            tid[i] = nv + nq;
            for (int k = 0; k < 3; k++)
                q[3 * nq + k] = t[k];
            nq++;
        } else {
            tid[i] = i;
        }
    }
    if (!bad) {
        for (Py_ssize_t f = 0; f < nf && !bad; f++) {
            const int64_t *t = front + 3 * f;
            if (t[0] < 0 || t[0] >= nv || t[1] < 0 || t[1] >= nv || t[2] < 0 ||
                t[2] >= nv || tid[t[0]] < 0 || tid[t[1]] < 0 || tid[t[2]] < 0) {
                bad = 1;
                break;
            }
            int64_t b0 = tid[t[2]], b1 = tid[t[1]], b2 = tid[t[0]];
            /* A back face on unmoved vertices only is its front face
             * reversed: it blocks nothing the front does not */
            if (b0 == t[2] && b1 == t[1] && b2 == t[0])
                continue;
            cand[3 * nc] = b0;
            cand[3 * nc + 1] = b1;
            cand[3 * nc + 2] = b2;
            nc++;
        }
        /* Stitches, all first halves then all second halves */
        for (int half = 0; half < 2 && !bad; half++) {
            for (Py_ssize_t e = 0; e < ne; e++) {
                int64_t ea = edges[2 * e], eb = edges[2 * e + 1];
                if (ea < 0 || ea >= nv || eb < 0 || eb >= nv || tid[ea] < 0 ||
                    tid[eb] < 0) {
                    bad = 1;
                    break;
                }
                int64_t *c3 = cand + 3 * nc;
                if (half == 0) {
                    c3[0] = eb;
                    c3[1] = ea;
                    c3[2] = tid[ea];
                } else {
                    c3[0] = eb;
                    c3[1] = tid[ea];
                    c3[2] = tid[eb];
                }
                nc++;
            }
        }
    }
    if (!bad) {
#pragma omp parallel for schedule(static) if (nc > PAR_MIN)
        for (Py_ssize_t f = 0; f < nc; f++) {
            const double *pt[3];
            for (int k = 0; k < 3; k++) {
                int64_t i = cand[3 * f + k];
                pt[k] = i < nv ? v + 3 * i : q + 3 * (i - nv);
            }
            keep[f] = (unsigned char)proper_triangle(pt[0], pt[1], pt[2], rel);
        }
        for (Py_ssize_t f = 0; f < nc; f++)
            nk += keep[f];
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        index_error(fn, "used`/`front`/`edges");
        goto done;
    }
    if (nv + nq > INT32_MAX) {
        PyErr_Format(PyExc_MemoryError,
                     "%s: %lld vertices are more than 32-bit face ids hold", fn,
                     (long long)(nv + nq));
        goto done;
    }
    bq = PyByteArray_FromStringAndSize((const char *)q,
                                       3 * nq * (Py_ssize_t)sizeof(double));
    bf = PyByteArray_FromStringAndSize(NULL, 3 * nk * (Py_ssize_t)sizeof(int32_t));
    if (bq == NULL || bf == NULL)
        goto done;
    /* int32, the mesh's own type: the front's faces join them as they are */
    int32_t *out = (int32_t *)PyByteArray_AS_STRING(bf);
    Py_ssize_t j = 0;
    for (Py_ssize_t f = 0; f < nc; f++) {
        if (!keep[f])
            continue;
        for (int k = 0; k < 3; k++)
            out[3 * j + k] = (int32_t)cand[3 * f + k];
        j++;
    }
    ret = Py_BuildValue("(OO)", bq, bf);
done:
    Py_XDECREF(bq);
    Py_XDECREF(bf);
    free(tid);
    free(q);
    free(cand);
    free(keep);
    arr_release(a, 7);
    return ret;
}

/* masked_mean(x, mask, out): out (3,) = the mean of the rows of x (n, 3)
 * where mask (n,) holds, numpy's x[mask].mean(0) bit for bit: each column
 * summed row by row in order (as numpy reduces the first axis of a C-ordered
 * array), then divided by the count; NaN where no row is taken. Without the
 * gathered copy, and one pass where numpy's reduction loops a row at a
 * time. */
PyObject *k_masked_mean(PyObject *self, PyObject *args)
{
    static const char *fn = "masked_mean";
    PyObject *o[3];
    Arr a[3] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOO:masked_mean", &o[0], &o[1], &o[2]))
        return NULL;
    const Py_ssize_t sx[] = {ANY, 3}, s3[] = {3};
    if (arr_get(o[0], fn, "x", E_F64, 0, 2, sx, &a[0]) < 0)
        goto done;
    const Py_ssize_t n = LEN(a[0], 0), sn[] = {n};
    if (arr_get(o[1], fn, "mask", E_BOOL, 0, 1, sn, &a[1]) < 0 ||
        arr_get(o[2], fn, "out", E_F64, 1, 1, s3, &a[2]) < 0)
        goto done;
    const double *x = DATA(a[0], double);
    const unsigned char *m = DATA(a[1], unsigned char);
    double *out = DATA(a[2], double);
    double s0 = 0.0, s1 = 0.0, s2 = 0.0;
    Py_ssize_t count = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) {
        if (!m[i])
            continue;
        s0 += x[3 * i];
        s1 += x[3 * i + 1];
        s2 += x[3 * i + 2];
        count++;
    }
    Py_END_ALLOW_THREADS
    out[0] = s0 / (double)count;
    out[1] = s1 / (double)count;
    out[2] = s2 / (double)count;
    RETURN_NONE(ret);
done:
    arr_release(a, 3);
    return ret;
}
