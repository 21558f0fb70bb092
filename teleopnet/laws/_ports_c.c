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

/* One call: its inputs (8 arguments: dq, s_in, q_tilde, b, r2b, K, K_d — None allowed for
 * the local —, dt) and its three new output arrays. */
typedef struct {
    npy_intp n;
    const double *dq, *s;
    double *qt;
    double b, r2b, K, K_d, dt;
    int vel; /* the velocity-driven local termination */
    PyObject *tau, *out, *dqs;
    double *t, *o, *d;
} Step;

#define DATA(o) ((double *)PyArray_DATA((PyArrayObject *)(o)))

static void release(Step *st)
{
    Py_XDECREF(st->tau);
    Py_XDECREF(st->out);
    Py_XDECREF(st->dqs);
}

/* parse the arguments and allocate the outputs; -1 with an exception set (nothing written) */
static int begin(Step *st, PyObject *const *args, Py_ssize_t nargs, int local)
{
    double c[5];
    int i;
    if (nargs != 8) {
        PyErr_SetString(PyExc_TypeError, "teleopnet.laws._ports_c: 8 arguments expected");
        return -1;
    }
    st->n = -1;
    st->tau = st->out = st->dqs = NULL;
    if ((st->dq = vec(args[0], &st->n, 0)) == NULL || (st->s = vec(args[1], &st->n, 0)) == NULL
        || (st->qt = vec(args[2], &st->n, 1)) == NULL) {
        refuse();
        return -1;
    }
    st->vel = local && args[6] == Py_None;
    for (i = 3; i < 8; ++i) {
        c[i - 3] = (i == 6 && st->vel) ? 0.0 : PyFloat_AsDouble(args[i]);
        if (c[i - 3] == -1.0 && PyErr_Occurred())
            return -1;
    }
    st->b = c[0], st->r2b = c[1], st->K = c[2], st->K_d = c[3], st->dt = c[4];
    st->tau = PyArray_SimpleNew(1, &st->n, NPY_DOUBLE);
    st->out = PyArray_SimpleNew(1, &st->n, NPY_DOUBLE);
    if (st->vel) {
        st->dqs = args[0]; /* dq_s = dq */
        Py_INCREF(st->dqs);
    } else
        st->dqs = PyArray_SimpleNew(1, &st->n, NPY_DOUBLE);
    if (st->tau == NULL || st->out == NULL || st->dqs == NULL) {
        release(st);
        return -1;
    }
    st->t = DATA(st->tau), st->o = DATA(st->out), st->d = DATA(st->dqs);
    return 0;
}

/* the tuple (tau_s, the wave to send, dq_s), which takes the references */
static PyObject *result(Step *st)
{
    PyObject *t = PyTuple_New(3);
    if (t == NULL) {
        release(st);
        return NULL;
    }
    PyTuple_SET_ITEM(t, 0, st->tau);
    PyTuple_SET_ITEM(t, 1, st->out);
    PyTuple_SET_ITEM(t, 2, st->dqs);
    return t;
}

/* LocalPort._solve */
static PyObject *local(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Step st;
    npy_intp i;
    (void)self;
    if (begin(&st, args, nargs, 1) < 0)
        return NULL;
    {
        const npy_intp n = st.n;
        const double *dq = st.dq, *s = st.s, b = st.b, r2b = st.r2b, K = st.K, K_d = st.K_d;
        const double dt = st.dt, den = b + K_d;
        double *qt = st.qt, *t = st.t, *o = st.o, *d = st.d;
        if (st.vel)
            for (i = 0; i < n; ++i)
                t[i] = r2b * s[i] + b * dq[i]; /* (11) with (13); d is dq */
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
    return result(&st);
}

/* RemotePort._solve */
static PyObject *remote(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Step st;
    npy_intp i;
    (void)self;
    if (begin(&st, args, nargs, 0) < 0)
        return NULL;
    {
        const npy_intp n = st.n;
        const double *dq = st.dq, *s = st.s, b = st.b, r2b = st.r2b, K = st.K, K_d = st.K_d;
        const double dt = st.dt, den = b + K_d, mK = -K, mK_d = -K_d;
        double *qt = st.qt, *t = st.t, *o = st.o, *d = st.d;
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
    return result(&st);
}

static PyMethodDef methods[] = {
    {"local", (PyCFunction)(void (*)(void))local, METH_FASTCALL,
     "local(dq, s_minus, q_tilde, b, r2b, K, K_d, dt) -> (tau_s, s_plus, dq_s)"},
    {"remote", (PyCFunction)(void (*)(void))remote, METH_FASTCALL,
     "remote(dq, s_plus, q_tilde, b, r2b, K, K_d, dt) -> (tau_s, s_minus, dq_s)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "teleopnet.laws._ports_c",
    .m_doc = "The scattering terminations' algebra of teleopnet.laws._ports in C (optional)",
    .m_size = -1,
    .m_methods = methods,
};

PyMODINIT_FUNC PyInit__ports_c(void)
{
    PyObject *m;
    import_array();
    m = PyModule_Create(&module);
    return m;
}
