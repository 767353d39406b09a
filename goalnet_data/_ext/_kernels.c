/* Compiled hot loops of the build (optional: goalnet_data._ext falls back to numpy without them).
 *
 * Plain CPython C API + the buffer protocol (no numpy headers at build time). Every function reads
 * C-contiguous float64 / int64 buffers whose sizes it checks, and computes bit for bit what the numpy code
 * beside it computes: the same IEEE operations on the same operands, in the same order. That needs a
 * compiler that neither contracts a*b+c into an FMA nor reassociates: setup.py builds this file with
 * -ffp-contract=off and never -ffast-math.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#define TIE_REL 1e-14 /* frenet._TIE_REL */

/* np.maximum / np.minimum / np.clip on float64: NaN propagates, and on equal values (+0 vs -0) the bound
 * is returned (``t > lo ? t : lo``), as numpy does. */
static inline double clip(double t, double lo, double hi) {
    if (isnan(t)) return t;
    t = t > lo ? t : lo;
    return t < hi ? t : hi;
}

static int expect(const Py_buffer *b, Py_ssize_t n, Py_ssize_t item, const char *name) {
    if (n < 0 || b->len != n * item) {
        PyErr_Format(PyExc_ValueError, "_kernels: %s has %zd bytes, expected %zd", name, b->len, n * item);
        return -1;
    }
    return 0;
}

/* One path's per-segment values: local origin o = its first point, s0 = seg_start - o, (s0 . v), |v|^2, and the
 * clip bounds of t (frenet._project_prepared, the same operations). */
typedef struct {
    double *s0x, *s0y, *sv, *len2, *lo, *hi, *d2;
    const double *v, *len, *cum;
    double ox, oy;
    Py_ssize_t n_seg; /* valid segments, a prefix */
} PathPrep;

static void prep_path(PathPrep *P, const double *origin, const double *seg_start, const double *seg_vec,
                      const double *seg_len, const double *cum, int64_t n_valid, int extend) {
    P->ox = origin[0];
    P->oy = origin[1];
    P->v = seg_vec;
    P->len = seg_len;
    P->cum = cum;
    P->n_seg = (Py_ssize_t)n_valid - 1;
    for (Py_ssize_t j = 0; j < P->n_seg; j++) {
        P->s0x[j] = seg_start[2 * j] - P->ox;
        P->s0y[j] = seg_start[2 * j + 1] - P->oy;
        P->len2[j] = seg_len[j] * seg_len[j];
        P->sv[j] = P->s0x[j] * seg_vec[2 * j] + P->s0y[j] * seg_vec[2 * j + 1];
        P->lo[j] = (extend && j == 0) ? -INFINITY : 0.0;
        P->hi[j] = (extend && j == P->n_seg - 1) ? INFINITY : 1.0;
    }
}

/* One world point against a prepared path: the first segment within rounding of the closest one (ties to the
 * earlier segment), then along / cross on it. */
static void project_point(const PathPrep *P, const double *point, double *along, double *cross, int64_t *segment) {
    const double qx = point[0] - P->ox, qy = point[1] - P->oy;
    const double *vb = P->v;
    double best = INFINITY;
    int any_nan = 0;
    for (Py_ssize_t j = 0; j < P->n_seg; j++) {
        const double vx = vb[2 * j], vy = vb[2 * j + 1];
        const double qv = qx * vx + qy * vy;
        const double u = clip((qv - P->sv[j]) / P->len2[j], P->lo[j], P->hi[j]);
        const double dx = qx - (u * vx + P->s0x[j]);
        const double dy = qy - (u * vy + P->s0y[j]);
        const double d = dx * dx + dy * dy;
        P->d2[j] = d;
        if (isnan(d))
            any_nan = 1;
        else if (d < best)
            best = d;
    }
    /* a NaN minimum (overflow) matches nothing, and numpy's argmax of all-False is 0 */
    Py_ssize_t k = 0;
    if (!any_nan) {
        const double thr = best + (1.0 + best) * TIE_REL;
        while (k < P->n_seg - 1 && !(P->d2[k] <= thr)) k++;
    }
    const double vx = vb[2 * k], vy = vb[2 * k + 1];
    const double qv = qx * vx + qy * vy;
    const double u = clip((qv - P->sv[k]) / P->len2[k], P->lo[k], P->hi[k]);
    const double dx = qx - (P->s0x[k] + u * vx);
    const double dy = qy - (P->s0y[k] + u * vy);
    *along = P->cum[k] + u * P->len[k];
    *cross = (vx * dy - vy * dx) / P->len[k];
    *segment = (int64_t)k;
}

static int check_n_valid(const int64_t *nv, Py_ssize_t n, Py_ssize_t L) {
    for (Py_ssize_t b = 0; b < n; b++) {
        if (nv[b] < 2 || nv[b] > L) {
            PyErr_SetString(PyExc_ValueError, "_kernels: n_valid outside [2, L]");
            return -1;
        }
    }
    return 0;
}

static double *scratch_for(PathPrep *P, Py_ssize_t S) {
    double *scratch = (double *)malloc(sizeof(double) * (size_t)S * 7);
    if (scratch == NULL) {
        PyErr_NoMemory();
        return NULL;
    }
    P->s0x = scratch;
    P->s0y = scratch + S;
    P->sv = scratch + 2 * S;
    P->len2 = scratch + 3 * S;
    P->lo = scratch + 4 * S;
    P->hi = scratch + 5 * S;
    P->d2 = scratch + 6 * S;
    return scratch;
}

/* project(B, T, S, L, q, origin, seg_start, seg_vec, seg_len, cum, n_valid, extend_ends, along, cross, segment)
 *
 * frenet._project_prepared for B paths of L points (S = L - 1 segments) and T points each:
 * q (B, T, 2), origin (B, 2), seg_start / seg_vec (B, S, 2), seg_len (B, S), cum (B, L) float64,
 * n_valid (B,) int64 (2 <= n_valid <= L, checked); writes along / cross (B, T) float64 and segment (B, T) int64.
 */
static PyObject *project(PyObject *self, PyObject *args) {
    (void)self;
    Py_ssize_t B, T, S, L;
    int extend;
    Py_buffer q, org, ss, sv, sl, cm, nv, al, cr, sg;
    if (!PyArg_ParseTuple(args, "nnnny*y*y*y*y*y*y*pw*w*w*", &B, &T, &S, &L, &q, &org, &ss, &sv, &sl, &cm, &nv,
                          &extend, &al, &cr, &sg))
        return NULL;
    PyObject *result = NULL;
    double *scratch = NULL;
    PathPrep P;
    if (S != L - 1 || S < 1 || B < 0 || T < 0) {
        PyErr_SetString(PyExc_ValueError, "_kernels.project: bad dimensions");
        goto done;
    }
    if (expect(&q, B * T * 2, 8, "q") || expect(&org, B * 2, 8, "origin") || expect(&ss, B * S * 2, 8, "seg_start") ||
        expect(&sv, B * S * 2, 8, "seg_vec") || expect(&sl, B * S, 8, "seg_len") || expect(&cm, B * L, 8, "cum") ||
        expect(&nv, B, 8, "n_valid") || expect(&al, B * T, 8, "along") || expect(&cr, B * T, 8, "cross") ||
        expect(&sg, B * T, 8, "segment"))
        goto done;
    const int64_t *NV = (const int64_t *)nv.buf;
    if (check_n_valid(NV, B, L) || (scratch = scratch_for(&P, S)) == NULL) goto done;
    Py_BEGIN_ALLOW_THREADS;
    const double *Q = (const double *)q.buf, *O = (const double *)org.buf, *SS = (const double *)ss.buf;
    const double *V = (const double *)sv.buf, *SL = (const double *)sl.buf, *CM = (const double *)cm.buf;
    double *AL = (double *)al.buf, *CR = (double *)cr.buf;
    int64_t *SG = (int64_t *)sg.buf;
    for (Py_ssize_t b = 0; b < B; b++) {
        prep_path(&P, O + 2 * b, SS + b * S * 2, V + b * S * 2, SL + b * S, CM + b * L, NV[b], extend);
        for (Py_ssize_t t = 0; t < T; t++)
            project_point(&P, Q + (b * T + t) * 2, AL + b * T + t, CR + b * T + t, SG + b * T + t);
    }
    Py_END_ALLOW_THREADS;
    result = Py_None;
    Py_INCREF(result);
done:
    free(scratch);
    PyBuffer_Release(&q);
    PyBuffer_Release(&org);
    PyBuffer_Release(&ss);
    PyBuffer_Release(&sv);
    PyBuffer_Release(&sl);
    PyBuffer_Release(&cm);
    PyBuffer_Release(&nv);
    PyBuffer_Release(&al);
    PyBuffer_Release(&cr);
    PyBuffer_Release(&sg);
    return result;
}

/* project_masked(P, K, R, B, S, L, q, mask, rows, prep_rows, origin, seg_start, seg_vec, seg_len, cum, n_valid,
 *                extend_ends, along, cross, segment)
 *
 * frenet.path_from_world_masked: q (P, K, 2) float64, mask (P, K) bool (1 byte each); rows (R,) int64, the
 * paths with selected points in increasing order, and prep_rows (R,) int64, the row of each in the B prepared
 * paths (origin (B, 2), seg_start / seg_vec (B, S, 2), seg_len (B, S), cum (B, L), n_valid (B,)). Writes the
 * selected points' along / cross / segment in np.nonzero(mask) order (M = mask.sum() values each).
 */
static PyObject *project_masked(PyObject *self, PyObject *args) {
    (void)self;
    Py_ssize_t NP, K, R, B, S, L;
    int extend;
    Py_buffer q, mk, rw, pr, org, ss, sv, sl, cm, nv, al, cr, sg;
    if (!PyArg_ParseTuple(args, "nnnnnny*y*y*y*y*y*y*y*y*y*pw*w*w*", &NP, &K, &R, &B, &S, &L, &q, &mk, &rw, &pr,
                          &org, &ss, &sv, &sl, &cm, &nv, &extend, &al, &cr, &sg))
        return NULL;
    PyObject *result = NULL;
    double *scratch = NULL;
    PathPrep P;
    Py_ssize_t M = al.len / 8;
    if (S != L - 1 || S < 1 || NP < 0 || K < 0 || R < 0 || B < 0) {
        PyErr_SetString(PyExc_ValueError, "_kernels.project_masked: bad dimensions");
        goto done;
    }
    if (expect(&q, NP * K * 2, 8, "q") || expect(&mk, NP * K, 1, "mask") || expect(&rw, R, 8, "rows") ||
        expect(&pr, R, 8, "prep_rows") || expect(&org, B * 2, 8, "origin") || expect(&ss, B * S * 2, 8, "seg_start") ||
        expect(&sv, B * S * 2, 8, "seg_vec") || expect(&sl, B * S, 8, "seg_len") || expect(&cm, B * L, 8, "cum") ||
        expect(&nv, B, 8, "n_valid") || expect(&cr, M, 8, "cross") || expect(&sg, M, 8, "segment"))
        goto done;
    const int64_t *NV = (const int64_t *)nv.buf, *RW = (const int64_t *)rw.buf, *PR = (const int64_t *)pr.buf;
    const unsigned char *MK = (const unsigned char *)mk.buf;
    Py_ssize_t count = 0;
    for (Py_ssize_t r = 0; r < R; r++) {
        if (RW[r] < 0 || RW[r] >= NP || (r > 0 && RW[r] <= RW[r - 1]) || PR[r] < 0 || PR[r] >= B) {
            PyErr_SetString(PyExc_ValueError, "_kernels.project_masked: rows not increasing or out of range");
            goto done;
        }
        for (Py_ssize_t k = 0; k < K; k++) count += MK[RW[r] * K + k] != 0;
    }
    if (count != M) {
        PyErr_Format(PyExc_ValueError, "_kernels.project_masked: %zd selected points in rows, %zd outputs", count, M);
        goto done;
    }
    if (check_n_valid(NV, B, L) || (scratch = scratch_for(&P, S)) == NULL) goto done;
    Py_BEGIN_ALLOW_THREADS;
    const double *Q = (const double *)q.buf, *O = (const double *)org.buf, *SS = (const double *)ss.buf;
    const double *V = (const double *)sv.buf, *SL = (const double *)sl.buf, *CM = (const double *)cm.buf;
    double *AL = (double *)al.buf, *CR = (double *)cr.buf;
    int64_t *SG = (int64_t *)sg.buf;
    Py_ssize_t pos = 0;
    for (Py_ssize_t r = 0; r < R; r++) {
        const Py_ssize_t b = PR[r], p = RW[r];
        prep_path(&P, O + 2 * b, SS + b * S * 2, V + b * S * 2, SL + b * S, CM + b * L, NV[b], extend);
        for (Py_ssize_t k = 0; k < K; k++) {
            if (!MK[p * K + k]) continue;
            project_point(&P, Q + (p * K + k) * 2, AL + pos, CR + pos, SG + pos);
            pos++;
        }
    }
    Py_END_ALLOW_THREADS;
    result = Py_None;
    Py_INCREF(result);
done:
    free(scratch);
    PyBuffer_Release(&q);
    PyBuffer_Release(&mk);
    PyBuffer_Release(&rw);
    PyBuffer_Release(&pr);
    PyBuffer_Release(&org);
    PyBuffer_Release(&ss);
    PyBuffer_Release(&sv);
    PyBuffer_Release(&sl);
    PyBuffer_Release(&cm);
    PyBuffer_Release(&nv);
    PyBuffer_Release(&al);
    PyBuffer_Release(&cr);
    PyBuffer_Release(&sg);
    return result;
}

static PyMethodDef methods[] = {
    {"project", project, METH_VARARGS, "frenet._project_prepared's search and closest point (see _kernels.c)."},
    {"project_masked", project_masked, METH_VARARGS, "frenet.path_from_world_masked's projection (_kernels.c)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels", "goalnet's compiled hot loops.", -1, methods};

#ifndef GOALNET_SOURCE_SHA256
#define GOALNET_SOURCE_SHA256 "" /* built without setup.py: no check */
#endif

PyMODINIT_FUNC PyInit__kernels(void) {
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && PyModule_AddStringConstant(m, "SOURCE_SHA256", GOALNET_SOURCE_SHA256) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
