/* What the compiled kernels (_bp_kernel.c, _shape_kernel.c, _simplex_kernel.c) share:
 * checking a buffer holds whole rows, and releasing the buffers a call took. */
#ifndef BLENDSYNTH_KERNEL_H
#define BLENDSYNTH_KERNEL_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>

/* 1 if b holds whole rows of row_bytes (their count in *count unless NULL); else 0 with a ValueError. */
static inline int whole(Py_buffer *b, Py_ssize_t row_bytes, Py_ssize_t *count, const char *name)
{
    if (row_bytes <= 0 || b->len % row_bytes != 0) {
        PyErr_Format(PyExc_ValueError, "%s: not whole rows", name);
        return 0;
    }
    if (count) *count = b->len / row_bytes;
    return 1;
}

static inline void release(Py_buffer **buffers, size_t n)
{
    for (size_t i = 0; i < n; i++) PyBuffer_Release(buffers[i]);
}

/* Release the buffers and return None on success (ok), NULL with the error set otherwise. */
static inline PyObject *finish(Py_buffer **buffers, size_t n, int ok)
{
    release(buffers, n);
    if (!ok) return NULL;
    Py_RETURN_NONE;
}

#define RELEASE(buffers) release(buffers, sizeof(buffers) / sizeof(buffers[0]))
#define FINISH(buffers, ok) finish(buffers, sizeof(buffers) / sizeof(buffers[0]), ok)

#endif
