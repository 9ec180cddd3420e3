/* The chroma transfer's window sums, compiled ahead of time (specdenoise.chroma_transfer).

   rows() computes, for each output pixel p, sums over the 225 taps q of its (2r+1)²
   window of w·value, w = exp(−spatial(q−p) − Σ_c (guide_c(q) − guide_c(p))²) over 9 guide
   planes (3 log colors, 6 aux, pre-scaled by Python), for each value plane (r, g, b, Y,
   |Y|, and with demodulation the 3 albedo planes), then turns the sums into the pixel's
   output (finish()). The weight is symmetric in p and q, so each pair of pixels is
   weighed once and added to both (row_pair()); eight pixels of a row are one vector
   (sixteen with AVX-512), and a row's sums over the column offsets stay in registers. The
   vector code is _transfer_kernel.h, compiled once per vector width.

   Planes come channel-first and zero-padded by r on every side (pad()), so a tap beyond
   the image adds w·0: it counts nothing, like a tap that does not exist. Every pixel gets
   its sums in one fixed order (block_sums()), so its bits do not depend on how rows are
   split into bands or threads. Both functions release the GIL: Python threads run them
   on separate blocks of rows at once. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>

#include "_buffers.h"

#define GUIDES 9
#define PLAIN_VALUES 5        /* r, g, b, Y, |Y| */
#define DEMODULATED_VALUES 8  /* and the demodulation albedo's r, g, b */
/* Floats per vector of the widest copy: a plane row holds MAX_LANES − 1 floats beyond
   its right padding, so that any copy's last vector of a row reads inside its plane. */
#define MAX_LANES 16

/* The instruction sets a call may use (rows()'s ``isa``): the widest one the CPU has, at
   or below the one asked for, runs. */
enum { ISA_PLAIN, ISA_AVX2, ISA_AVX512 };
static const char *const ISA_NAMES[] = {"plain", "avx2", "avx512"};
#if defined(__x86_64__) && defined(__GNUC__)
#define HAVE_VECTOR_PATHS 1
#endif

static int isa_of(int widest) {
#ifdef HAVE_VECTOR_PATHS
    if (widest >= ISA_AVX512 && __builtin_cpu_supports("avx512f") &&
        __builtin_cpu_supports("avx512dq"))
        return ISA_AVX512;
    if (widest >= ISA_AVX2 && __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))
        return ISA_AVX2;
#endif
    return ISA_PLAIN;
}

typedef struct {
    const float *guides, *values, *spatial;  /* planes (channel, row, column); taps */
    const float *oidn, *guide_luma, *albedo_luma;  /* of the output rows */
    float *out;
    Py_ssize_t stride, plane;  /* floats per plane row, per plane */
    int radius, width, values_count;
    float luma_weights[3], min_net_luma, min_albedo;
} Band;

/* One output pixel from its window's sums: OIDN's luminance with the window's
   chromaticity, Σw·rgb · Y_oidn / Σw·Y; with demodulation (and an albedo), the light on
   the window's surfaces on the pixel's own albedo, m_c = a_c·Σw·rgb_c / Σw·a_c, scaled to
   Y_oidn. Where the window holds no light, or so much negative light that the ratio is
   unreliable, OIDN's color. Σw·a_c ≥ a_c > 0 (the pixel's own tap, the floor). */
static inline __attribute__((always_inline)) void finish(const Band *b, const float *sums,
                                                           const float *own_albedo, Py_ssize_t p) {
    float *out = b->out + 3 * p;
    const float luma = b->guide_luma[p];
    if (!(sums[3] > b->min_net_luma * sums[4])) {
        memcpy(out, b->oidn + 3 * p, 3 * sizeof(float));
        return;
    }
    const float q = luma / sums[3];
    for (int c = 0; c < 3; c++) out[c] = sums[c] * q;
    if (b->values_count == DEMODULATED_VALUES && b->albedo_luma[p] > b->min_albedo) {
        float m[3], norm = 0.0f;
        for (int c = 0; c < 3; c++) {
            m[c] = own_albedo[c] * sums[c] / sums[PLAIN_VALUES + c];
            norm += b->luma_weights[c] * m[c];
        }
        if (norm > 0.0f)
            for (int c = 0; c < 3; c++) out[c] = m[c] * (luma / norm);
    }
}

/* The 8-lane copy: plain SSE2, and AVX2 + FMA (transfer_rows_avx2). */
#define LANES 8
#include "_transfer_kernel.h"
#undef LANES

static void transfer_rows(const Band *b, int first, int last, float *acc, float *weights,
                          int padded) {
    rows_of_8(b, first, last, acc, weights, padded);
}

#ifdef HAVE_VECTOR_PATHS
__attribute__((target("avx2,fma"))) static void transfer_rows_avx2(const Band *b, int first,
                                                                   int last, float *acc,
                                                                   float *weights, int padded) {
    rows_of_8(b, first, last, acc, weights, padded);
}

/* The 16-lane copy, for AVX-512: on a CPU that runs 512-bit vectors at full width (AMD
   Zen 5) the transfer took 0.73× the AVX2 copy's time, bit for bit the same output. */
#pragma GCC push_options
#pragma GCC target("avx512f,avx512dq,avx2,fma")
#define LANES 16
#include "_transfer_kernel.h"
#undef LANES
static void transfer_rows_avx512(const Band *b, int first, int last, float *acc,
                                 float *weights, int padded) {
    rows_of_16(b, first, last, acc, weights, padded);
}
#pragma GCC pop_options
#endif
/* Zeroed scratch of ``floats`` floats, on transparent huge pages where it spans one. A
   1080p band's sums are ≈ 35 MB: on 4 KiB pages that is 9,000 page faults per thread per
   call, and page faults taken by two threads at once cost ≈ 10× one thread's (the
   kernel's TLB shootdowns), which made a frame's first band 2.5× slower than the next. */
#define HUGE_PAGE ((size_t)2 << 20)
static float *zeroed_scratch(size_t floats) {
    const size_t bytes = floats * sizeof(float);
    void *p = NULL;
    if (bytes < HUGE_PAGE) return calloc(floats ? floats : 1, sizeof(float));
    const size_t rounded = (bytes + HUGE_PAGE - 1) / HUGE_PAGE * HUGE_PAGE;
    if (posix_memalign(&p, HUGE_PAGE, rounded) != 0) return NULL;
#ifdef MADV_HUGEPAGE
    madvise(p, rounded, MADV_HUGEPAGE);  /* advice only: without it, 4 KiB pages */
#endif
    memset(p, 0, bytes);
    return p;
}

PyDoc_STRVAR(rows_doc,
"rows(guides, values, spatial, oidn, guide_luma, albedo_luma, out, radius, width, stride,\n"
"     rows, first, last, luma_weights, min_net_luma, min_albedo, isa=2)\n\n"
"Output rows first … last−1 of a band of ``rows`` rows into ``out`` (rows×width×3).\n"
"``guides`` (9 planes) and ``values`` (5, or 8 with demodulation) are channel-first,\n"
"(rows + 2·radius)×stride per plane, zero-padded (pad()); ``spatial`` the (2r+1)² tap\n"
"exponents; ``oidn`` (rows×width×3), ``guide_luma`` and ``albedo_luma`` (rows×width;\n"
"the latter unused without demodulation) are of the output rows. All float32, C order.\n"
"``isa``: the widest instruction set it may use (0 plain, 1 AVX2 + FMA, 2 AVX-512; see\n"
"isa()), so that tests can run the narrower copies on a CPU that has more.");

PyDoc_STRVAR(isa_doc,
"isa(widest=2) -> str\n\n"
"The instruction set rows() runs with on this CPU at most ``widest``: \"plain\",\n"
"\"avx2\" or \"avx512\".");

static PyObject *isa(PyObject *self, PyObject *args) {
    int widest = ISA_AVX512;
    if (!PyArg_ParseTuple(args, "|i:isa", &widest)) return NULL;
    return PyUnicode_FromString(ISA_NAMES[isa_of(widest)]);
}

static PyObject *rows(PyObject *self, PyObject *args) {
    Py_buffer guides, values, spatial, oidn, guide_luma, albedo_luma, out;
    int radius, width, band_rows, first, last;
    Py_ssize_t stride;
    int widest = ISA_AVX512;  /* lower: a narrower copy where the CPU has more (tests) */
    Band b;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*w*iiniii(fff)ff|i:rows", &guides, &values, &spatial,
                          &oidn, &guide_luma, &albedo_luma, &out, &radius, &width, &stride,
                          &band_rows, &first, &last, &b.luma_weights[0], &b.luma_weights[1],
                          &b.luma_weights[2], &b.min_net_luma, &b.min_albedo, &widest))
        return NULL;
    const Py_ssize_t side = 2 * (Py_ssize_t)radius + 1, plane = (band_rows + side - 1) * stride;
    const Py_ssize_t pixels = (Py_ssize_t)band_rows * width;
    const int values_count = (int)(values.len / (Py_ssize_t)sizeof(float) / (plane ? plane : 1));
    int ok = 1;
    if (radius < 0 || width < 1 || band_rows < 0 || first < 0 || last > band_rows ||
        stride < width + 2 * (Py_ssize_t)radius + MAX_LANES - 1 ||
        (values_count != PLAIN_VALUES && values_count != DEMODULATED_VALUES)) {
        PyErr_SetString(PyExc_ValueError, "rows: inconsistent sizes");
        ok = 0;
    }
    ok = ok && has_floats(&guides, GUIDES * plane, "guides") &&
         has_floats(&values, values_count * plane, "values") &&
         has_floats(&spatial, side * side, "spatial") && has_floats(&oidn, 3 * pixels, "oidn") &&
         has_floats(&guide_luma, pixels, "guide_luma") && has_floats(&out, 3 * pixels, "out") &&
         (values_count == PLAIN_VALUES || has_floats(&albedo_luma, pixels, "albedo_luma"));
    if (ok) {
        b.guides = guides.buf, b.values = values.buf, b.spatial = spatial.buf;
        b.oidn = oidn.buf, b.guide_luma = guide_luma.buf, b.albedo_luma = albedo_luma.buf;
        b.out = out.buf, b.stride = stride, b.plane = plane, b.radius = radius;
        b.width = width, b.values_count = values_count;
        const int isa = isa_of(widest), lanes = isa == ISA_AVX512 ? 16 : 8;
        const int padded = (width + lanes - 1) / lanes * lanes;
        const size_t acc_floats = (size_t)values_count * (last > first ? last - first : 0) * padded;
        const size_t weights_floats = (size_t)(2 * radius + 1) * (padded + 2 * radius);
        float *acc = zeroed_scratch(acc_floats + 1);
        float *weights = zeroed_scratch(weights_floats);
        if (acc == NULL || weights == NULL) {
            PyErr_NoMemory();
            ok = 0;
        } else {
            Py_BEGIN_ALLOW_THREADS
#ifdef HAVE_VECTOR_PATHS
            if (isa == ISA_AVX512)
                transfer_rows_avx512(&b, first, last, acc, weights, padded);
            else if (isa == ISA_AVX2)
                transfer_rows_avx2(&b, first, last, acc, weights, padded);
            else
#endif
                transfer_rows(&b, first, last, acc, weights, padded);
            Py_END_ALLOW_THREADS
        }
        free(acc);
        free(weights);
    }
    Py_buffer *all[] = {&guides, &values, &spatial, &oidn, &guide_luma, &albedo_luma, &out};
    for (size_t i = 0; i < sizeof all / sizeof *all; i++) PyBuffer_Release(all[i]);
    if (!ok) return NULL;
    Py_RETURN_NONE;
}

PyDoc_STRVAR(pad_doc,
"pad(source, planes, rows, width, channels, stride, plane_rows, top, left, scale, absolute)\n\n"
"Channel c of ``source`` (rows×width×channels, float32, C order) times ``scale``\n"
"(its absolute value with ``absolute``) into plane c of ``planes`` (channels ×\n"
"plane_rows × stride) from row ``top``, column ``left``; the rest is left as it is.");

static PyObject *pad(PyObject *self, PyObject *args) {
    Py_buffer source, planes;
    int rows, width, channels, plane_rows, top, left, absolute;
    Py_ssize_t stride;
    float scale;
    if (!PyArg_ParseTuple(args, "y*w*iiiniiifp:pad", &source, &planes, &rows, &width, &channels,
                          &stride, &plane_rows, &top, &left, &scale, &absolute))
        return NULL;
    const Py_ssize_t plane = (Py_ssize_t)plane_rows * stride;
    int ok = 1;
    if (rows < 0 || width < 0 || channels < 1 || top < 0 || left < 0 || top + rows > plane_rows ||
        left + width > stride) {
        PyErr_SetString(PyExc_ValueError, "pad: inconsistent sizes");
        ok = 0;
    }
    ok = ok && has_floats(&source, (Py_ssize_t)rows * width * channels, "source") &&
         has_floats(&planes, channels * plane, "planes");
    if (ok) {
        const float *src = source.buf;
        float *dst = planes.buf;
        Py_BEGIN_ALLOW_THREADS
        for (int y = 0; y < rows; y++)
            for (int c = 0; c < channels; c++) {
                float *to = dst + c * plane + (top + y) * stride + left;
                const float *from = src + (Py_ssize_t)y * width * channels + c;
                for (int x = 0; x < width; x++) {
                    const float v = from[(Py_ssize_t)x * channels] * scale;
                    to[x] = absolute ? (v < 0.0f ? -v : v) : v;
                }
            }
        Py_END_ALLOW_THREADS
    }
    PyBuffer_Release(&source);
    PyBuffer_Release(&planes);
    if (!ok) return NULL;
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"rows", rows, METH_VARARGS, rows_doc},
    {"pad", pad, METH_VARARGS, pad_doc},
    {"isa", isa, METH_VARARGS, isa_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "specdenoise._transfer",
    "The chroma transfer's compiled window sums (see _transfer.c).", -1, methods,
};

/* Exported so that Python sizes the planes (their padding, their counts) from these one
   definitions. */
PyMODINIT_FUNC PyInit__transfer(void) {
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && (PyModule_AddIntConstant(m, "MAX_LANES", MAX_LANES) < 0 ||
                      PyModule_AddIntConstant(m, "GUIDES", GUIDES) < 0 ||
                      PyModule_AddIntConstant(m, "PLAIN_VALUES", PLAIN_VALUES) < 0 ||
                      PyModule_AddIntConstant(m, "DEMODULATED_VALUES", DEMODULATED_VALUES) < 0)) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
