/* What the compiled kernels (sim/_rover_kernel.c, sim/_copter_kernel.c) share: Python's
 * min / max on two floats (min(a, b) returns a unless b < a; max(a, b) returns a unless
 * b > a: C's fmin / fmax differ on signed zeros), a growing byte buffer the results are
 * pushed into and handed to Python as a bytearray, and math.hypot asked of Python. */
#ifndef PROTEAN_KERNEL_BUF_H
#define PROTEAN_KERNEL_BUF_H

#include <Python.h>
#include <string.h>

#define PYMIN(a, b) ((b) < (a) ? (b) : (a))
#define PYMAX(a, b) ((b) > (a) ? (b) : (a))

typedef struct {
    char *p;
    size_t len, cap;
} Buf;

static int buf_push(Buf *b, const void *src, size_t n) {
    if (b->len + n > b->cap) {
        size_t cap = b->cap ? b->cap : 4096;
        while (cap < b->len + n) cap *= 2;
        char *q = realloc(b->p, cap);
        if (!q) return -1;
        b->p = q;
        b->cap = cap;
    }
    memcpy(b->p + b->len, src, n);
    b->len += n;
    return 0;
}

/* the buffer's bytes as a new bytearray (the buffer is kept: free it with its owner) */
static PyObject *take(Buf *b) {
    return PyByteArray_FromStringAndSize(b->p ? b->p : "", (Py_ssize_t)b->len);
}

/* math.hypot(a, b) (CPython's own correctly-rounded norm, not libm's hypot) by vectorcall;
 * a Python error sets *failed and gives 0 */
static double call_hypot(PyObject *hypot, double a, double b, int *failed) {
    PyObject *args[2] = {PyFloat_FromDouble(a), PyFloat_FromDouble(b)};
    PyObject *r = NULL;
    if (args[0] && args[1]) r = PyObject_Vectorcall(hypot, args, 2, NULL);
    Py_XDECREF(args[0]);
    Py_XDECREF(args[1]);
    if (!r) {
        *failed = 1;
        return 0.0;
    }
    double h = PyFloat_AsDouble(r);
    Py_DECREF(r);
    return h;
}

#endif
