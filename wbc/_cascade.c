/* wbc._cascade: the Bayesian cascade of Eq. 7-9 in compiled code.
 *
 * The same computation as wbc.gaussian.condition_augmented applied task after
 * task (wbc.solvers.bayes.cascade), for the control loop, where the numpy
 * version spends its time in ~10 numpy/LAPACK calls per task of 0.3-2 us
 * each.  Plain C over the buffer protocol: no numpy headers, no BLAS; the
 * sizes of whole-body control (n <= ~50 joints, tasks of a few rows) make
 * the loops cheaper than the calls they replace.
 *
 * run(X, mean, cov, constraints, marginal, rcond) -> (done, prior_scale, steps)
 *
 *   X            (n, n+1) float64, C-contiguous, writeable: filled with
 *                [cov | mean], then updated in place, task after task:
 *                  T = A X = [A S_q | A m_q],   G = A S_q A^T,  S = S_x + G,
 *                  r = b - A m_q,  S = L L^T (Cholesky),
 *                  marginal (Eq. 8):  K = S^-1 [A S_q | -r],
 *                                     X -= K_q^T [G K_q | -r]
 *                  posterior:         W = L^-1 [A S_q | -r],
 *                                     X -= W_q^T W
 *                (K_q, W_q: the first n columns), which gives the mean of
 *                Eq. 7, m' = m_q + S_q A^T S^-1 r, and the covariance.
 *   mean, cov    the prior, (n,) and (n, n) float64, any strides.
 *   constraints  a sequence of objects with float64 arrays A (m, n),
 *                b (m,), cov (m, m) (wbc.SoftConstraint), highest priority
 *                first.
 *   marginal     true: Eq. 8; false: plain conditioning.
 *   rcond        a pivot of the Cholesky factor, squared, at or below
 *                rcond * (|A|_F^2 max diag cov + tr S_x) -- the task's
 *                scale under the original prior -- counts as singular.
 *
 *   done         the number of tasks applied.  The cascade stops before
 *                the first singular task (S not positive definite, or a
 *                pivot under the floor): X then holds the result of the
 *                tasks above it, and the caller continues with the
 *                pseudo-inverse of wbc.gaussian.condition_augmented.
 *   prior_scale  max diag cov, as wbc.gaussian.task_scale wants it.
 *   steps        one bytes object per applied task: S then L, (m, m) each,
 *                row-major float64 (for the condition number, computed
 *                from them when read); None for a task with no rows.
 */
#define WBC_MODULE "wbc._cascade"
#include "_buffers.h"
#include <math.h>

/* y[0:len] += s * sum_t c[t * cs] * R[t * rs + 0:len], t < k: the one loop of every product below.
 * Four rows of R at a time (y is loaded and stored once per four); a block whose four
 * coefficients are zero (joints off a task's chain) is skipped. */
static void accumulate(double *restrict y, double s, const double *restrict c, Py_ssize_t cs,
                       const double *restrict R, Py_ssize_t rs, Py_ssize_t k, Py_ssize_t len) {
    Py_ssize_t t = 0;
    for (; t + 4 <= k; t += 4) {
        const double c0 = s * c[t * cs], c1 = s * c[(t + 1) * cs], c2 = s * c[(t + 2) * cs],
                     c3 = s * c[(t + 3) * cs];
        if (c0 == 0.0 && c1 == 0.0 && c2 == 0.0 && c3 == 0.0) continue;
        const double *r0 = R + t * rs, *r1 = r0 + rs, *r2 = r1 + rs, *r3 = r2 + rs;
        for (Py_ssize_t j = 0; j < len; j++) y[j] += c0 * r0[j] + c1 * r1[j] + c2 * r2[j] + c3 * r3[j];
    }
    for (; t < k; t++) {
        const double c0 = s * c[t * cs];
        if (c0 == 0.0) continue;
        const double *r0 = R + t * rs;
        for (Py_ssize_t j = 0; j < len; j++) y[j] += c0 * r0[j];
    }
}

static PyObject *run(PyObject *self, PyObject *args) {
    PyObject *Xo, *meano, *covo, *cons, *seq = NULL, *steps = NULL, *result = NULL;
    int marginal;
    double rcond;
    if (!PyArg_ParseTuple(args, "OOOOpd", &Xo, &meano, &covo, &cons, &marginal, &rcond)) return NULL;

    View Xv, mv, cv;
    Xv.held = mv.held = cv.held = 0;
    double *work = NULL;
    if (view_get(Xo, &Xv, 2, 1, "X") < 0) return NULL;
    const Py_ssize_t n = Xv.rows, w = n + 1;
    if (Xv.cols != w || !PyBuffer_IsContiguous(&Xv.buf, 'C')) {
        PyErr_SetString(PyExc_ValueError, "wbc._cascade: X must be a C-contiguous (n, n+1) array");
        goto fail;
    }
    double *X = (double *)Xv.buf.buf;
    if (view_get(meano, &mv, 1, 0, "mean") < 0 || view_get(covo, &cv, 2, 0, "cov") < 0) goto fail;
    if (mv.rows != n || cv.rows != n || cv.cols != n) {
        PyErr_SetString(PyExc_ValueError, "wbc._cascade: mean, cov and X disagree on n");
        goto fail;
    }
    double prior_scale = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        for (Py_ssize_t j = 0; j < n; j++) X[i * w + j] = AT(cv, i, j);
        X[i * w + n] = AT(mv, i, 0);
        if (X[i * w + i] > prior_scale) prior_scale = X[i * w + i];
    }
    view_release(&mv);
    view_release(&cv);

    /* a tuple of our own: reading an attribute can run Python code, which must not be able to
     * shrink the caller's list under us */
    seq = PySequence_Tuple(cons);
    if (!seq) goto fail;
    const Py_ssize_t k = PyTuple_GET_SIZE(seq);
    PyObject **items = &PyTuple_GET_ITEM(seq, 0);
    steps = PyList_New(0);
    if (!steps) goto fail;

    Py_ssize_t cap = 0; /* largest m, for the workspace */
    Py_ssize_t done = 0;
    for (Py_ssize_t t = 0; t < k; t++) {
        View Av, bv, Sv;
        Av.held = bv.held = Sv.held = 0;
        PyObject *Ao = PyObject_GetAttrString(items[t], "A");
        PyObject *bo = Ao ? PyObject_GetAttrString(items[t], "b") : NULL;
        PyObject *So = bo ? PyObject_GetAttrString(items[t], "cov") : NULL;
        int bad = !So || view_get(Ao, &Av, 2, 0, "A") < 0 || view_get(bo, &bv, 1, 0, "b") < 0
                  || view_get(So, &Sv, 2, 0, "cov") < 0;
        Py_XDECREF(Ao);
        Py_XDECREF(bo);
        Py_XDECREF(So);
        const Py_ssize_t m = bad ? 0 : Av.rows;
        if (!bad && (Av.cols != n || bv.rows != m || Sv.rows != m || Sv.cols != m)) {
            PyErr_Format(PyExc_ValueError, "wbc._cascade: constraint %zd has inconsistent shapes", t);
            bad = 1;
        }
        if (!bad && m == 0) {
            bad = PyList_Append(steps, Py_None) < 0;
            if (!bad) done++;
            view_release(&Av), view_release(&bv), view_release(&Sv);
            if (bad) goto fail;
            continue;
        }
        if (!bad && m > cap) {
            /* A (m n), T, K, R (m w each), G, S, L (m m each) */
            double *nw = PyMem_Realloc(work, sizeof(double) * (size_t)(m * n + 3 * m * w + 3 * m * m));
            if (!nw) {
                PyErr_NoMemory();
                bad = 1;
            } else {
                work = nw;
                cap = m;
            }
        }
        if (bad) {
            view_release(&Av), view_release(&bv), view_release(&Sv);
            goto fail;
        }
        double *A = work, *T = A + m * n, *K = T + m * w, *R = K + m * w, *G = R + m * w, *S = G + m * m,
               *L = S + m * m;
        double fro = 0.0, tr = 0.0;
        for (Py_ssize_t a = 0; a < m; a++)
            for (Py_ssize_t i = 0; i < n; i++) {
                const double v = AT(Av, a, i);
                A[a * n + i] = v;
                fro += v * v;
            }
        for (Py_ssize_t a = 0; a < m; a++) tr += AT(Sv, a, a);
        const double floor = rcond * (fro * prior_scale + tr);

        /* T = A X = [A S_q | A m_q] */
        memset(T, 0, sizeof(double) * (size_t)(m * w));
        for (Py_ssize_t a = 0; a < m; a++) accumulate(T + a * w, 1.0, A + a * n, 1, X, w, n, w);
        /* G = A S_q A^T; S = S_x + G (lower triangle, as LAPACK's lower=1 reads it); T[:, n] = -r */
        for (Py_ssize_t a = 0; a < m; a++) {
            for (Py_ssize_t c = 0; c <= a; c++) {
                double s = 0.0;
                const double *Ta = T + a * w, *Ac = A + c * n;
                for (Py_ssize_t i = 0; i < n; i++) s += Ta[i] * Ac[i];
                G[a * m + c] = G[c * m + a] = s;
                S[a * m + c] = S[c * m + a] = s + AT(Sv, a, c);
            }
            T[a * w + n] -= AT(bv, a, 0);
        }
        view_release(&Av), view_release(&bv), view_release(&Sv);

        /* S = L L^T; singular when a pivot is not positive or not above the floor */
        int singular = 0;
        memset(L, 0, sizeof(double) * (size_t)(m * m));
        for (Py_ssize_t j = 0; j < m && !singular; j++) {
            double d = S[j * m + j];
            for (Py_ssize_t c = 0; c < j; c++) d -= L[j * m + c] * L[j * m + c];
            if (!(d > 0.0) || (floor > 0.0 && !(d > floor))) {
                singular = 1;
                break;
            }
            const double ljj = sqrt(d);
            L[j * m + j] = ljj;
            for (Py_ssize_t i = j + 1; i < m; i++) {
                double s = S[i * m + j];
                for (Py_ssize_t c = 0; c < j; c++) s -= L[i * m + c] * L[j * m + c];
                L[i * m + j] = s / ljj;
            }
        }
        if (singular) break; /* X untouched by this task: the caller takes over */

        /* forward substitution, K = L^-1 T, row by row over all w columns */
        for (Py_ssize_t a = 0; a < m; a++) {
            double *Ka = K + a * w;
            memcpy(Ka, T + a * w, sizeof(double) * (size_t)w);
            accumulate(Ka, -1.0, L + a * m, 1, K, w, a, w);
            const double inv = 1.0 / L[a * m + a];
            for (Py_ssize_t j = 0; j < w; j++) Ka[j] *= inv;
        }
        const double *U, *V; /* X -= U_q^T V */
        if (marginal) {
            /* back substitution, K = L^-T (L^-1 T) = S^-1 T */
            for (Py_ssize_t a = m - 1; a >= 0; a--) {
                double *Ka = K + a * w;
                accumulate(Ka, -1.0, L + (a + 1) * m + a, m, K + (a + 1) * w, w, m - a - 1, w);
                const double inv = 1.0 / L[a * m + a];
                for (Py_ssize_t j = 0; j < w; j++) Ka[j] *= inv;
            }
            /* R = [G K_q | -r] */
            for (Py_ssize_t a = 0; a < m; a++) {
                double *Ra = R + a * w;
                memset(Ra, 0, sizeof(double) * (size_t)n);
                accumulate(Ra, 1.0, G + a * m, 1, K, w, m, n);
                Ra[n] = T[a * w + n];
            }
            U = K, V = R;
        } else {
            U = K, V = K; /* W = L^-1 [A S_q | -r] */
        }
        for (Py_ssize_t i = 0; i < n; i++) accumulate(X + i * w, -1.0, U + i, w, V, w, m, w);

        PyObject *st = PyBytes_FromStringAndSize(NULL, (Py_ssize_t)(2 * m * m * sizeof(double)));
        if (!st) goto fail;
        memcpy(PyBytes_AS_STRING(st), S, sizeof(double) * (size_t)(m * m));
        memcpy(PyBytes_AS_STRING(st) + sizeof(double) * (size_t)(m * m), L, sizeof(double) * (size_t)(m * m));
        int err = PyList_Append(steps, st);
        Py_DECREF(st);
        if (err < 0) goto fail;
        done++;
    }
    result = Py_BuildValue("(ndO)", done, prior_scale, steps);

fail:
    PyMem_Free(work);
    Py_XDECREF(steps);
    Py_XDECREF(seq);
    view_release(&Xv);
    view_release(&mv);
    view_release(&cv);
    return result;
}

static PyMethodDef methods[] = {
    {"run", run, METH_VARARGS,
     "run(X, mean, cov, constraints, marginal, rcond) -> (done, prior_scale, steps): the Bayesian cascade of "
     "Eq. 7-9 in place on X = [cov | mean]; see the module source for the contract."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_cascade",
                                    "The Bayesian cascade of Eq. 7-9 in compiled code (wbc.solvers.bayes).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__cascade(void) { return PyModule_Create(&module); }
