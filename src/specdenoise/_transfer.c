/* The chroma transfer's window sums, compiled ahead of time (specdenoise.chroma_transfer).

   rows() gathers, for each output pixel p, the 225 taps q of its (2r+1)² window:
   w = exp(−spatial(q−p) − Σ_c (guide_c(q) − guide_c(p))²) over 9 guide planes (3 log
   colors, 6 aux, pre-scaled by Python), and sums w·value over the value planes (r, g, b,
   Y, |Y|, and with demodulation the 3 albedo planes), then turns the sums into the
   pixel's output. Eight pixels of a row are one vector: their 9 guides and up to 8 sums
   stay in registers over all taps, so no sum is stored until the window is done.

   Planes come channel-first and zero-padded by r on every side (pad()), so a tap beyond
   the image adds w·0: it counts nothing, like a tap that does not exist. Every pixel adds
   its taps in one fixed order (window rows top to bottom, columns left to right), so its
   bits do not depend on how rows are split into bands or threads. Both functions release
   the GIL: Python threads run them on separate rows at once. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>

#define LANES 8
#define GUIDES 9
#define PLAIN_VALUES 5        /* r, g, b, Y, |Y| */
#define DEMODULATED_VALUES 8  /* and the demodulation albedo's r, g, b */

typedef float vfloat __attribute__((vector_size(LANES * sizeof(float))));
typedef int32_t vint __attribute__((vector_size(LANES * sizeof(int32_t))));

/* AVX2 + FMA where the CPU has them (chosen per call, rows()), plain SSE2 otherwise. */
#if defined(__x86_64__) && defined(__GNUC__)
#define HAVE_AVX2_PATH 1
#endif

static inline __attribute__((always_inline)) vfloat load(const float *p) {
    vfloat v;
    memcpy(&v, p, sizeof v);  /* an unaligned vector load */
    return v;
}

static inline __attribute__((always_inline)) vfloat splat(float x) { return (vfloat){0} + x; }

/* exp(−z) for z ≥ 0, as z·log2(e) = n + f: 2⁻ⁿ from the exponent bits, e^(−f·ln2) from
   a Taylor polynomial to f⁶ (|f·ln2| ≤ ln2/2: relative error < 2e-7). z is clamped at
   87 (e⁻⁸⁷ ≈ 1.6e-38, float32's smallest normal). libm's expf does not vectorize. */
static inline __attribute__((always_inline)) vfloat exp_negative(vfloat z) {
    const vfloat top = splat(87.0f);
    const vint below = z < top;
    const vfloat t = (vfloat)(((vint)z & below) | ((vint)top & ~below)) * 1.44269504088896341f;
    const vint n = __builtin_convertvector(t + 0.5f, vint);
    const vfloat f = (t - __builtin_convertvector(n, vfloat)) * -0.693147180559945309f;
    vfloat p = f * (1.0f / 720.0f) + (1.0f / 120.0f);
    p = p * f + (1.0f / 24.0f);
    p = p * f + (1.0f / 6.0f);
    p = p * f + 0.5f;
    p = p * f + 1.0f;
    p = p * f + 1.0f;
    return p * (vfloat)((127 - n) << 23);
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

/* The window sums of row k's pixels into ``sums`` (values_count planes of ``padded``
   floats each). The taps' loop alone: finish() inside it would cost it registers. */
static inline __attribute__((always_inline)) void row_sums(const Band *b, int k, float *sums,
                                                             int padded, const int values_count) {
    /* Locals, not b's fields, in the loops: the compiler then keeps them in registers. */
    const float *guides = b->guides, *values = b->values, *spatial = b->spatial;
    const Py_ssize_t stride = b->stride, plane = b->plane;
    const int radius = b->radius, side = 2 * radius + 1;
    for (int x = 0; x < b->width; x += LANES) {
        const Py_ssize_t own = (k + radius) * stride + x + radius;
        vfloat guide[GUIDES], sum[DEMODULATED_VALUES];
        for (int c = 0; c < GUIDES; c++) guide[c] = load(guides + c * plane + own);
        for (int v = 0; v < values_count; v++) sum[v] = splat(0.0f);
        for (int dy = 0; dy < side; dy++) {
            const float *row = guides + (k + dy) * stride + x;
            const float *value_row = values + (k + dy) * stride + x;
            for (int dx = 0; dx < side; dx++) {
                vfloat z = splat(spatial[dy * side + dx]);
                for (int c = 0; c < GUIDES; c++) {
                    const vfloat d = load(row + c * plane + dx) - guide[c];
                    z += d * d;
                }
                const vfloat w = exp_negative(z);
                for (int v = 0; v < values_count; v++)
                    sum[v] += w * load(value_row + v * plane + dx);
            }
        }
        for (int v = 0; v < values_count; v++)
            memcpy(sums + v * padded + x, &sum[v], sizeof(vfloat));
    }
}

/* Output rows first … last−1; ``sums`` is scratch for one row's window sums. The sums'
   loop comes in two copies with the value count fixed, so that the compiler unrolls it. */
static inline __attribute__((always_inline)) void rows_of(const Band *b, int first, int last,
                                                            float *sums, int padded) {
    const int demodulated = b->values_count == DEMODULATED_VALUES;
    for (int k = first; k < last; k++) {
        if (demodulated)
            row_sums(b, k, sums, padded, DEMODULATED_VALUES);
        else
            row_sums(b, k, sums, padded, PLAIN_VALUES);
        const float *own_albedo = b->values + PLAIN_VALUES * b->plane +
                                  (k + b->radius) * b->stride + b->radius;
        for (int x = 0; x < b->width; x++) {
            float pixel[DEMODULATED_VALUES], albedo[3] = {0.0f, 0.0f, 0.0f};
            for (int v = 0; v < b->values_count; v++) pixel[v] = sums[v * padded + x];
            for (int c = 0; c < 3 && demodulated; c++) albedo[c] = own_albedo[c * b->plane + x];
            finish(b, pixel, albedo, (Py_ssize_t)k * b->width + x);
        }
    }
}

static void transfer_rows(const Band *b, int first, int last, float *sums, int padded) {
    rows_of(b, first, last, sums, padded);
}

#ifdef HAVE_AVX2_PATH
__attribute__((target("avx2,fma"))) static void transfer_rows_avx2(const Band *b, int first,
                                                                   int last, float *sums,
                                                                   int padded) {
    rows_of(b, first, last, sums, padded);
}
#endif

static int has_floats(const Py_buffer *buffer, Py_ssize_t floats, const char *name) {
    if (buffer->len < floats * (Py_ssize_t)sizeof(float)) {
        PyErr_Format(PyExc_ValueError, "%s: %zd bytes, need %zd", name, buffer->len,
                     floats * (Py_ssize_t)sizeof(float));
        return 0;
    }
    return 1;
}

PyDoc_STRVAR(rows_doc,
"rows(guides, values, spatial, oidn, guide_luma, albedo_luma, out, radius, width, stride,\n"
"     rows, first, last, luma_weights, min_net_luma, min_albedo)\n\n"
"Output rows first … last−1 of a band of ``rows`` rows into ``out`` (rows×width×3).\n"
"``guides`` (9 planes) and ``values`` (5, or 8 with demodulation) are channel-first,\n"
"(rows + 2·radius)×stride per plane, zero-padded (pad()); ``spatial`` the (2r+1)² tap\n"
"exponents; ``oidn`` (rows×width×3), ``guide_luma`` and ``albedo_luma`` (rows×width;\n"
"the latter unused without demodulation) are of the output rows. All float32, C order.");

static PyObject *rows(PyObject *self, PyObject *args) {
    Py_buffer guides, values, spatial, oidn, guide_luma, albedo_luma, out;
    int radius, width, band_rows, first, last;
    Py_ssize_t stride;
    Band b;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*w*iiniii(fff)ff:rows", &guides, &values, &spatial,
                          &oidn, &guide_luma, &albedo_luma, &out, &radius, &width, &stride,
                          &band_rows, &first, &last, &b.luma_weights[0], &b.luma_weights[1],
                          &b.luma_weights[2], &b.min_net_luma, &b.min_albedo))
        return NULL;
    const Py_ssize_t side = 2 * (Py_ssize_t)radius + 1, plane = (band_rows + side - 1) * stride;
    const Py_ssize_t pixels = (Py_ssize_t)band_rows * width;
    const int values_count = (int)(values.len / (Py_ssize_t)sizeof(float) / (plane ? plane : 1));
    int ok = 1;
    if (radius < 0 || width < 1 || band_rows < 0 || first < 0 || last > band_rows ||
        stride < width + 2 * (Py_ssize_t)radius + LANES - 1 ||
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
        const int padded = (width + LANES - 1) / LANES * LANES;
        float *sums = PyMem_RawMalloc(DEMODULATED_VALUES * (size_t)padded * sizeof(float));
        if (sums == NULL) {
            PyErr_NoMemory();
            ok = 0;
        } else {
            Py_BEGIN_ALLOW_THREADS
#ifdef HAVE_AVX2_PATH
            if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))
                transfer_rows_avx2(&b, first, last, sums, padded);
            else
#endif
                transfer_rows(&b, first, last, sums, padded);
            Py_END_ALLOW_THREADS
            PyMem_RawFree(sums);
        }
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
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "specdenoise._transfer",
    "The chroma transfer's compiled window sums (see _transfer.c).", -1, methods,
};

PyMODINIT_FUNC PyInit__transfer(void) { return PyModule_Create(&module); }
