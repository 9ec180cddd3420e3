/* What both compiled modules (_transfer.c, _gate.c) check before they read or write a
   buffer's raw memory. Include after Python.h. */

#ifndef SPECDENOISE_BUFFERS_H
#define SPECDENOISE_BUFFERS_H

/* 1 if ``buffer`` holds at least ``floats`` floats; else a ValueError naming it, and 0. */
static int has_floats(const Py_buffer *buffer, Py_ssize_t floats, const char *name) {
    if (buffer->len < floats * (Py_ssize_t)sizeof(float)) {
        PyErr_Format(PyExc_ValueError, "%s: %zd bytes, need %zd", name, buffer->len,
                     floats * (Py_ssize_t)sizeof(float));
        return 0;
    }
    return 1;
}

#endif
