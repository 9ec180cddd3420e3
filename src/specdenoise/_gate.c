/* The gate's logits, compiled (specdenoise.infer): one 3×3 convolution from the network's
   last C feature planes to one plane, zero padding, as the ONNX graph's last Conv computes
   it. onnxruntime computes such a C → 1 convolution as a block of 16 output channels, 15 of
   them wasted: in the int8 graph it cost as much as a 40 → 16 convolution, and SRd ran
   ≈ 0.94× as long with it here (docs/decisions.md, "The gate's logits run natively").

   A row of output is summed over the C planes and the three kernel rows in one order,
   each kernel row's three taps as one expression; the compiler vectorizes the column loop.
   target_clones compiles it for AVX-512, AVX2 + FMA and plain x86-64 and picks one per
   CPU at load time (the copies with fused multiply-adds round alike, the plain one not
   quite: ≈ 1e-7 relative). The GIL is released: tiles run in threads. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include "_buffers.h"

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define CLONES
#endif

/* Output rows 0 … out_rows−1, columns 0 … out_cols−1 (a top-left crop of the rows × cols
   grid of ``features``, C × rows × cols) into ``out`` (out_rows × out_cols). */
CLONES static void logits_rows(const float *features, int channels, int rows, int cols,
                               const float *weight, float bias, float *out, int out_rows,
                               int out_cols) {
    for (int y = 0; y < out_rows; y++) {
        float *acc = out + (Py_ssize_t)y * out_cols;
        for (int x = 0; x < out_cols; x++) acc[x] = 0.0f;
        for (int c = 0; c < channels; c++)
            for (int dy = -1; dy <= 1; dy++) {
                const int yy = y + dy;
                if (yy < 0 || yy >= rows) continue;
                const float *row = features + ((Py_ssize_t)c * rows + yy) * cols;
                const float *k = weight + c * 9 + (dy + 1) * 3;
                const float left = k[0], centre = k[1], right = k[2];
                /* The first and last columns lack a neighbour beyond the grid (a tap of 0). */
                const int last = out_cols < cols ? out_cols : cols - 1;
                acc[0] += centre * row[0] + (cols > 1 ? right * row[1] : 0.0f);
                for (int x = 1; x < last; x++)
                    acc[x] += left * row[x - 1] + centre * row[x] + right * row[x + 1];
                if (last < out_cols && last > 0)
                    acc[last] += left * row[last - 1] + centre * row[last];
            }
        for (int x = 0; x < out_cols; x++) acc[x] += bias;
    }
}

PyDoc_STRVAR(logits_doc,
"logits(features, weight, bias, out, channels, rows, cols, out_rows, out_cols)\n\n"
"The 3×3 convolution of ``features`` (channels × rows × cols float32, C order) with\n"
"``weight`` (channels × 3 × 3) plus ``bias``, zero-padded, into ``out`` (out_rows ×\n"
"out_cols float32: the grid's top-left crop, out_rows ≤ rows, out_cols ≤ cols).");

static PyObject *logits(PyObject *self, PyObject *args) {
    Py_buffer features, weight, out;
    float bias;
    int channels, rows, cols, out_rows, out_cols;
    if (!PyArg_ParseTuple(args, "y*y*fw*iiiii:logits", &features, &weight, &bias, &out,
                          &channels, &rows, &cols, &out_rows, &out_cols))
        return NULL;
    int ok = 1;
    if (channels < 1 || rows < 1 || cols < 1 || out_rows < 0 || out_cols < 1 ||
        out_rows > rows || out_cols > cols) {
        PyErr_SetString(PyExc_ValueError, "logits: inconsistent sizes");
        ok = 0;
    }
    ok = ok && has_floats(&features, (Py_ssize_t)channels * rows * cols, "features") &&
         has_floats(&weight, (Py_ssize_t)channels * 9, "weight") &&
         has_floats(&out, (Py_ssize_t)out_rows * out_cols, "out");
    if (ok) {
        Py_BEGIN_ALLOW_THREADS
        logits_rows(features.buf, channels, rows, cols, weight.buf, bias, out.buf, out_rows,
                    out_cols);
        Py_END_ALLOW_THREADS
    }
    PyBuffer_Release(&features);
    PyBuffer_Release(&weight);
    PyBuffer_Release(&out);
    if (!ok) return NULL;
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"logits", logits, METH_VARARGS, logits_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "specdenoise._gate", "The gate's compiled logits (see _gate.c).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__gate(void) { return PyModule_Create(&module); }
