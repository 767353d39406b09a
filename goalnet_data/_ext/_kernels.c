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
        PyErr_Format(PyExc_ValueError, "_kernels.project: %s has %zd bytes, expected %zd", name, b->len, n * item);
        return -1;
    }
    return 0;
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
    for (Py_ssize_t b = 0; b < B; b++) {
        if (NV[b] < 2 || NV[b] > L) {
            PyErr_SetString(PyExc_ValueError, "_kernels.project: n_valid outside [2, L]");
            goto done;
        }
    }
    scratch = (double *)malloc(sizeof(double) * (size_t)S * 7);
    if (scratch == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS;
    double *s0x = scratch, *s0y = scratch + S, *svv = scratch + 2 * S, *len2 = scratch + 3 * S;
    double *lo = scratch + 4 * S, *hi = scratch + 5 * S, *d2 = scratch + 6 * S;
    const double *Q = (const double *)q.buf, *O = (const double *)org.buf, *SS = (const double *)ss.buf;
    const double *V = (const double *)sv.buf, *SL = (const double *)sl.buf, *CM = (const double *)cm.buf;
    double *AL = (double *)al.buf, *CR = (double *)cr.buf;
    int64_t *SG = (int64_t *)sg.buf;
    for (Py_ssize_t b = 0; b < B; b++) {
        const double ox = O[2 * b], oy = O[2 * b + 1];
        const double *ssb = SS + b * S * 2, *vb = V + b * S * 2, *lb = SL + b * S, *cb = CM + b * L;
        const Py_ssize_t n_seg = (Py_ssize_t)NV[b] - 1; /* valid segments: a prefix */
        for (Py_ssize_t j = 0; j < n_seg; j++) {
            s0x[j] = ssb[2 * j] - ox;
            s0y[j] = ssb[2 * j + 1] - oy;
            len2[j] = lb[j] * lb[j];
            svv[j] = s0x[j] * vb[2 * j] + s0y[j] * vb[2 * j + 1];
            lo[j] = (extend && j == 0) ? -INFINITY : 0.0;
            hi[j] = (extend && j == n_seg - 1) ? INFINITY : 1.0;
        }
        const double *qb = Q + b * T * 2;
        for (Py_ssize_t t = 0; t < T; t++) {
            const double qx = qb[2 * t] - ox, qy = qb[2 * t + 1] - oy;
            double best = INFINITY;
            int any_nan = 0;
            for (Py_ssize_t j = 0; j < n_seg; j++) {
                const double vx = vb[2 * j], vy = vb[2 * j + 1];
                const double qv = qx * vx + qy * vy;
                const double u = clip((qv - svv[j]) / len2[j], lo[j], hi[j]);
                const double dx = qx - (u * vx + s0x[j]);
                const double dy = qy - (u * vy + s0y[j]);
                const double d = dx * dx + dy * dy;
                d2[j] = d;
                if (isnan(d))
                    any_nan = 1;
                else if (d < best)
                    best = d;
            }
            /* the first segment within rounding of the minimum; a NaN minimum (overflow) matches nothing and
             * numpy's argmax of all-False is 0 */
            Py_ssize_t k = 0;
            if (!any_nan) {
                const double thr = best + (1.0 + best) * TIE_REL;
                while (k < n_seg - 1 && !(d2[k] <= thr)) k++;
            }
            const double vx = vb[2 * k], vy = vb[2 * k + 1];
            const double qv = qx * vx + qy * vy;
            const double u = clip((qv - svv[k]) / len2[k], lo[k], hi[k]);
            const double dx = qx - (s0x[k] + u * vx);
            const double dy = qy - (s0y[k] + u * vy);
            AL[b * T + t] = cb[k] + u * lb[k];
            CR[b * T + t] = (vx * dy - vy * dx) / lb[k];
            SG[b * T + t] = (int64_t)k;
        }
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

static PyMethodDef methods[] = {
    {"project", project, METH_VARARGS, "frenet._project_prepared's search and closest point (see _kernels.c)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels", "goalnet's compiled hot loops.", -1, methods};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
