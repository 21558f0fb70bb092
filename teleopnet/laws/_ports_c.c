/* teleopnet.laws._ports_c: the scattering terminations' per-tick algebra in C, an optional
 * speed-up of teleopnet/laws/_ports.py.
 *
 * _ports.py (LocalPort._solve, RemotePort._solve) is the reference and the readable source of the
 * equations; this file repeats their element-wise float operations one for one, in the same
 * order and with the same scalars, so both give the same bits (tests/test_native_ports.py checks
 * it; built with -ffp-contract=off: no fused multiply-add, NumPy's roundings). On 2- and
 * 6-vectors a port's ~10 NumPy operations cost ~3.7 µs, almost all of it NumPy's per-call
 * overhead; one call here costs ~0.4 µs.
 *
 * local(dq, s_minus, q_tilde, b, r2b, K, K_d, dt) -> (tau_s, s_plus, dq_s)
 * remote(dq, s_plus, q_tilde, b, r2b, K, K_d, dt) -> (tau_s, s_minus, dq_s)
 *
 * dq and the received wave: float64 C-contiguous arrays of one shape (n,); q_tilde: the port's
 * own writable float64 (n,) array, integrated in place when K != 0 (as the reference's +=);
 * K_d None: the velocity-driven local termination (dq_s is dq itself, as in the reference).
 * Anything else raises TypeError and the caller runs the reference. The outputs are new arrays.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_19_API_VERSION
#include <numpy/arrayobject.h>

/* the data of a float64 C-contiguous 1-D array of length n (n < 0: any length, stored in *n) */
static double *vec(PyObject *o, npy_intp *n, int writable)
{
    PyArrayObject *a;
    if (!PyArray_Check(o))
        return NULL;
    a = (PyArrayObject *)o;
    if (PyArray_TYPE(a) != NPY_DOUBLE || PyArray_NDIM(a) != 1 || !PyArray_IS_C_CONTIGUOUS(a)
        || !PyArray_ISNOTSWAPPED(a) || (writable && !PyArray_ISWRITEABLE(a)))
        return NULL;
    if (*n < 0)
        *n = PyArray_DIM(a, 0);
    else if (PyArray_DIM(a, 0) != *n)
        return NULL;
    return (double *)PyArray_DATA(a);
}

static PyObject *refuse(void)
{
    PyErr_SetString(PyExc_TypeError,
                    "teleopnet.laws._ports_c: float64 C-contiguous (n,) arrays expected");
    return NULL;
}

/* 8 arguments: dq, s_in, q_tilde, b, r2b, K, K_d (None allowed for the local), dt */
static int parse(PyObject *const *args, Py_ssize_t nargs, int local, npy_intp *n,
                 const double **dq, const double **s, double **qt, double *c, int *vel)
{
    int i;
    if (nargs != 8) {
        PyErr_SetString(PyExc_TypeError, "teleopnet.laws._ports_c: 8 arguments expected");
        return -1;
    }
    *n = -1;
    *dq = vec(args[0], n, 0);
    if (*dq == NULL || (*s = vec(args[1], n, 0)) == NULL || (*qt = vec(args[2], n, 1)) == NULL) {
        refuse();
        return -1;
    }
    *vel = local && args[6] == Py_None;
    for (i = 3; i < 8; ++i) {
        if (i == 6 && *vel) {
            c[i - 3] = 0.0;
            continue;
        }
        c[i - 3] = PyFloat_AsDouble(args[i]);
        if (c[i - 3] == -1.0 && PyErr_Occurred())
            return -1;
    }
    return 0;
}

static PyObject *result(PyObject *tau, PyObject *out, PyObject *dqs)
{
    PyObject *t;
    if (tau == NULL || out == NULL || dqs == NULL) {
        Py_XDECREF(tau);
        Py_XDECREF(out);
        Py_XDECREF(dqs);
        return NULL;
    }
    t = PyTuple_New(3);
    if (t == NULL) {
        Py_DECREF(tau);
        Py_DECREF(out);
        Py_DECREF(dqs);
        return NULL;
    }
    PyTuple_SET_ITEM(t, 0, tau); /* steals the references */
    PyTuple_SET_ITEM(t, 1, out);
    PyTuple_SET_ITEM(t, 2, dqs);
    return t;
}

#define NEW(n) PyArray_SimpleNew(1, &(n), NPY_DOUBLE)
#define DATA(o) ((double *)PyArray_DATA((PyArrayObject *)(o)))

/* LocalPort._solve */
static PyObject *local(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    npy_intp n, i;
    const double *dq, *s;
    double *qt, c[5];
    int vel;
    PyObject *tau, *out, *dqs;
    double *t, *o, *d;
    (void)self;
    if (parse(args, nargs, 1, &n, &dq, &s, &qt, c, &vel) < 0)
        return NULL;
    {
        const double b = c[0], r2b = c[1], K = c[2], K_d = c[3], dt = c[4];
        const double den = b + K_d;
        tau = NEW(n);
        out = NEW(n);
        if (vel) {
            dqs = args[0]; /* dq_s = dq */
            Py_INCREF(dqs);
        } else
            dqs = NEW(n);
        if (tau == NULL || out == NULL || dqs == NULL)
            return result(tau, out, dqs);
        t = DATA(tau), o = DATA(out), d = DATA(dqs);
        if (vel)
            for (i = 0; i < n; ++i)
                t[i] = r2b * s[i] + b * dq[i]; /* (11) with (13) */
        else if (K != 0.0)
            for (i = 0; i < n; ++i) {
                d[i] = ((K * qt[i] + K_d * dq[i]) - r2b * s[i]) / den; /* (15) */
                t[i] = K * qt[i] + K_d * (dq[i] - d[i]);               /* (16) / (23) */
                qt[i] = qt[i] + dt * (dq[i] - d[i]);
            }
        else
            for (i = 0; i < n; ++i) {
                d[i] = (K_d * dq[i] - r2b * s[i]) / den; /* (15), K = 0 */
                t[i] = K_d * (dq[i] - d[i]);             /* (23) */
            }
        for (i = 0; i < n; ++i)
            o[i] = (t[i] + b * d[i]) / r2b; /* (13) */
    }
    return result(tau, out, dqs);
}

/* RemotePort._solve */
static PyObject *remote(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    npy_intp n, i;
    const double *dq, *s;
    double *qt, c[5];
    int vel;
    PyObject *tau, *out, *dqs;
    double *t, *o, *d;
    (void)self;
    if (parse(args, nargs, 0, &n, &dq, &s, &qt, c, &vel) < 0)
        return NULL;
    {
        const double b = c[0], r2b = c[1], K = c[2], K_d = c[3], dt = c[4];
        const double den = b + K_d, mK = -K, mK_d = -K_d;
        tau = NEW(n);
        out = NEW(n);
        dqs = NEW(n);
        if (tau == NULL || out == NULL || dqs == NULL)
            return result(tau, out, dqs);
        t = DATA(tau), o = DATA(out), d = DATA(dqs);
        if (K != 0.0)
            for (i = 0; i < n; ++i) {
                d[i] = ((r2b * s[i] + K * qt[i]) + K_d * dq[i]) / den; /* (10) solved */
                t[i] = mK * qt[i] - K_d * (dq[i] - d[i]);
                qt[i] = qt[i] + dt * (dq[i] - d[i]);
            }
        else
            for (i = 0; i < n; ++i) {
                d[i] = (r2b * s[i] + K_d * dq[i]) / den; /* (10) solved, K = 0 */
                t[i] = mK_d * (dq[i] - d[i]);
            }
        for (i = 0; i < n; ++i)
            o[i] = (t[i] - b * d[i]) / r2b; /* (13) */
    }
    return result(tau, out, dqs);
}

static PyMethodDef methods[] = {
    {"local", (PyCFunction)(void (*)(void))local, METH_FASTCALL,
     "local(dq, s_minus, q_tilde, b, r2b, K, K_d, dt) -> (tau_s, s_plus, dq_s)"},
    {"remote", (PyCFunction)(void (*)(void))remote, METH_FASTCALL,
     "remote(dq, s_plus, q_tilde, b, r2b, K, K_d, dt) -> (tau_s, s_minus, dq_s)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_ports_c",
    "The scattering terminations' algebra of teleopnet.laws._ports in C (optional)", -1, methods,
};

PyMODINIT_FUNC PyInit__ports_c(void)
{
    import_array();
    return PyModule_Create(&module);
}
