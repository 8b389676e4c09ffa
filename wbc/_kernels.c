/* Compiled kernels of the control step: the part every backend shares, the QP/SOCP problem
 * build and the jerk law (see wbc/torques.py, wbc/robot/model.py, wbc/tasks.py,
 * wbc/backends/wrench_problem.py, wbc/backends/jerk.py and wbc/parametrization.py, which own
 * the maths and document it).
 *
 * The matrices of one step are tiny (nv ~ 30, 6 nc <= 24), so numpy's and LAPACK's per-call
 * overhead, not arithmetic, dominated these computations; here they are plain loops over
 * row-major float64 arrays read through numpy's C API (no numpy call in a kernel), called with
 * METH_FASTCALL. Most kernels allocate their outputs and return them; a few write into arrays
 * the caller passes (documented per kernel). Every function checks the shape of each array
 * and raises ValueError naming it on a mismatch.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>

#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

/* Return codes of torque_map. */
#define TORQUE_MAP_OK 0
#define TORQUE_MAP_NOT_POSITIVE_DEFINITE 1
#define TORQUE_MAP_NOT_CERTIFIED 2

/* The arguments of a METH_FASTCALL kernel (no argument tuple is built) as PyArg_ParseTuple
 * reads them, for the formats used here: 'O' an object (borrowed), 'd' a float, 'n' a
 * Py_ssize_t, 'p' a truth value (int). Returns 1, or 0 with an exception set (as
 * PyArg_ParseTuple does). */
static int unpack_args(const char *kernel, PyObject *const *args, Py_ssize_t nargs,
                       const char *format, ...) {
    const Py_ssize_t expected = (Py_ssize_t)strlen(format);
    if (nargs != expected) {
        PyErr_Format(PyExc_TypeError, "%s() takes %zd arguments (%zd given)", kernel, expected,
                     nargs);
        return 0;
    }
    va_list out;
    va_start(out, format);
    int status = 0;
    for (Py_ssize_t i = 0; i < nargs && status == 0; i++) {
        PyObject *arg = args[i];
        switch (format[i]) {
        case 'O':
            *va_arg(out, PyObject **) = arg;
            break;
        case 'd': {
            const double value = PyFloat_AsDouble(arg);
            if (value == -1.0 && PyErr_Occurred()) {
                status = -1;
            } else {
                *va_arg(out, double *) = value;
            }
            break;
        }
        case 'n': {
            const Py_ssize_t value = PyNumber_AsSsize_t(arg, PyExc_OverflowError);
            if (value == -1 && PyErr_Occurred()) {
                status = -1;
            } else {
                *va_arg(out, Py_ssize_t *) = value;
            }
            break;
        }
        default: { /* 'p' */
            const int value = PyObject_IsTrue(arg);
            if (value < 0) {
                status = -1;
            } else {
                *va_arg(out, int *) = value;
            }
        }
        }
    }
    va_end(out);
    return status == 0;
}

/* An array argument: its data, its element count, and the converted copy the kernel owns
 * (NULL when the kernel reads the caller's array itself). */
typedef struct {
    void *data;
    Py_ssize_t size;
    PyObject *owned;
    double scalar; /* a Python float read as a 1-element input: data points here */
} Buffer;

/* The numpy type number of each format: 'd' float64, 'q' int64 indices, '?' bool. */
static int format_type(char format) {
    return format == 'd' ? NPY_FLOAT64 : format == '?' ? NPY_BOOL : NPY_INT64;
}

/* Reads obj through numpy's C API (a few flag tests: the buffer protocol cost ~600
 * instructions per array, numpy building a format string each time). A read-only float64
 * input of another layout or dtype (a view, a Fortran-ordered array, a float32 array, a list,
 * a number) is converted, as numpy.ascontiguousarray(obj, float) and wbc.linalg.as_float64
 * do: the Python callers need not convert what they pass. Outputs and the int64 indices are
 * never converted. */
static int get_buffer(PyObject *obj, Buffer *buf, const char *name, char format,
                      Py_ssize_t size, int writable) {
    const int type = format_type(format);
    const int convertible = format == 'd' && !writable;
    PyArrayObject *array = PyArray_Check(obj) ? (PyArrayObject *)obj : NULL;
    const int type_ok = array != NULL && PyArray_EquivTypenums(PyArray_TYPE(array), type);
    const int layout_ok = array != NULL && PyArray_ISNOTSWAPPED(array) &&
                          (writable ? PyArray_ISCARRAY(array) : PyArray_ISCARRAY_RO(array));
    if (type_ok && layout_ok) {
        buf->data = PyArray_DATA(array);
        buf->size = PyArray_SIZE(array);
    } else if (convertible && PyFloat_CheckExact(obj)) {
        /* a scalar gain: numpy would allocate a 0-d array for it (~800 instructions) */
        buf->scalar = PyFloat_AS_DOUBLE(obj);
        buf->data = &buf->scalar;
        buf->size = 1;
    } else if (!convertible) {
        if (array != NULL && !type_ok) {
            PyErr_Format(PyExc_ValueError, "%s must be an array of %s", name,
                         format == 'd' ? "float64" : format == '?' ? "bool" : "int64");
        } else {
            PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous%s array", name,
                         writable ? " writable" : "");
        }
        return -1;
    } else {
        PyObject *converted =
            PyArray_FROMANY(obj, NPY_FLOAT64, 0, 0, NPY_ARRAY_CARRAY_RO | NPY_ARRAY_FORCECAST);
        if (converted == NULL) {
            PyObject *exc_type, *value, *traceback;
            PyErr_Fetch(&exc_type, &value, &traceback);
            PyErr_Format(PyExc_ValueError,
                         "%s must be a float64 array or convertible to one (%S)", name,
                         value != NULL ? value : Py_None);
            Py_XDECREF(exc_type);
            Py_XDECREF(value);
            Py_XDECREF(traceback);
            return -1;
        }
        buf->owned = converted;
        buf->data = PyArray_DATA((PyArrayObject *)converted);
        buf->size = PyArray_SIZE((PyArrayObject *)converted);
    }
    if (size >= 0 && buf->size != size) {
        PyErr_Format(PyExc_ValueError, "%s has %zd elements, expected %zd", name, buf->size,
                     size);
        return -1;
    }
    return 0;
}

static void release(Buffer *buffers, int count) {
    for (int i = 0; i < count; i++) {
        Py_CLEAR(buffers[i].owned);
    }
}

#define DATA(buffer) ((double *)(buffer).data)

/* A float64 array of any strides (pinocchio's matrices are column-major) seen as a
 * (rows, cols) matrix: a 2-d array, or a 1-d one as a single row. */
typedef struct {
    const char *data;
    int ndim;
    Py_ssize_t rows, cols, row_stride, col_stride;
    PyObject *owned;
} Strided;

/* Fills m, or returns -1 with no exception set (the caller names what it expected) when obj
 * is not a 1-d or 2-d float64 array (or convertible to one: a list, say). Release with
 * strided_release. */
static int get_strided(PyObject *obj, Strided *m) {
    m->owned = NULL;
    PyArrayObject *array = (PyArrayObject *)obj;
    if (!PyArray_Check(obj) || PyArray_TYPE(array) != NPY_FLOAT64 ||
        !PyArray_ISALIGNED(array) || !PyArray_ISNOTSWAPPED(array)) {
        m->owned = PyArray_FROMANY(obj, NPY_FLOAT64, 1, 2, NPY_ARRAY_ALIGNED);
        if (m->owned == NULL) {
            PyErr_Clear();
            return -1;
        }
        array = (PyArrayObject *)m->owned;
    }
    const int ndim = PyArray_NDIM(array);
    if (ndim < 1 || ndim > 2) {
        Py_CLEAR(m->owned);
        return -1;
    }
    const npy_intp *shape = PyArray_DIMS(array), *strides = PyArray_STRIDES(array);
    m->data = PyArray_BYTES(array);
    m->ndim = ndim;
    m->rows = ndim == 2 ? shape[0] : 1;
    m->cols = shape[ndim - 1];
    m->row_stride = ndim == 2 ? strides[0] : 0;
    m->col_stride = strides[ndim - 1];
    return 0;
}

static void strided_release(Strided *m) {
    Py_CLEAR(m->owned);
}

/* Outputs are allocated by the kernels (PyArray_SimpleNew costs less than an np.empty call
 * from Python) and returned. */
typedef struct {
    PyObject *arrays[12];
    int count;
} Outputs;

/* Adds a new C-contiguous array of numpy type `type` and shape (rows,) (cols < 0) or
 * (rows, cols) to out and returns its data, or NULL with an exception set. */
static void *add_output(Outputs *out, Py_ssize_t rows, Py_ssize_t cols, int type) {
    if (out->count == (int)(sizeof(out->arrays) / sizeof(out->arrays[0]))) {
        PyErr_SetString(PyExc_RuntimeError, "a kernel made more outputs than Outputs holds");
        return NULL;
    }
    const npy_intp dims[2] = {rows, cols};
    PyObject *array = PyArray_SimpleNew(cols < 0 ? 1 : 2, dims, type);
    if (array == NULL) {
        return NULL;
    }
    out->arrays[out->count++] = array;
    return PyArray_DATA((PyArrayObject *)array);
}

/* add_output for float64, the usual case. */
static double *new_output(Outputs *out, Py_ssize_t rows, Py_ssize_t cols) {
    return add_output(out, rows, cols, NPY_FLOAT64);
}

/* The tuple (status, *outputs) (status < 0: the outputs alone), taking the outputs'
 * references; NULL on failure. */
static PyObject *pack_outputs(Outputs *out, long status) {
    const int offset = status < 0 ? 0 : 1;
    PyObject *result = PyTuple_New(out->count + offset);
    if (result == NULL) {
        return NULL;
    }
    if (offset == 1) {
        PyObject *code = PyLong_FromLong(status);
        if (code == NULL) {
            Py_DECREF(result);
            return NULL;
        }
        PyTuple_SET_ITEM(result, 0, code);
    }
    for (int i = 0; i < out->count; i++) {
        PyTuple_SET_ITEM(result, i + offset, out->arrays[i]);
        out->arrays[i] = NULL;
    }
    out->count = 0;
    return result;
}

/* The tuple (value, array) of a kernel that returns a number and one new array (or
 * (value, None) when array is NULL); NULL on failure. */
static PyObject *value_and_array(double value, PyObject *array) {
    PyObject *number = PyFloat_FromDouble(value);
    if (number == NULL) {
        return NULL;
    }
    PyObject *result = PyTuple_Pack(2, number, array != NULL ? array : Py_None);
    Py_DECREF(number);
    return result;
}

/* The pair (the one output, None), taking the output's reference; NULL on failure. */
static PyObject *value_or_none_pair(Outputs *out) {
    PyObject *result = PyTuple_Pack(2, out->arrays[0], Py_None);
    if (result != NULL) {
        Py_CLEAR(out->arrays[0]);
        out->count = 0;
    }
    return result;
}

static void release_outputs(Outputs *out) {
    for (int i = 0; i < out->count; i++) {
        Py_CLEAR(out->arrays[i]);
    }
    out->count = 0;
}

#define AT(m, i, j) \
    (*(const double *)((m).data + (i) * (m).row_stride + (j) * (m).col_stride))

/* On x86-64 with gcc, a hot loop is also built for x86-64-v3 (AVX2: four doubles per
 * instruction instead of two), chosen when the module loads on a CPU that has it; the build
 * itself stays generic. The results are the same (no FMA contraction in ISO C mode). */
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define VECTOR_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define VECTOR_CLONES
#endif

/* start + sum_j a[j] b[j], summed in order j = 0, 1, ...: the row-times-vector products of
 * the kernels, with one order of additions wherever they are computed. */
static inline double dot_from(double start, const double *a, const double *b, Py_ssize_t n) {
    double value = start;
    for (Py_ssize_t j = 0; j < n; j++) {
        value += a[j] * b[j];
    }
    return value;
}

/* y += alpha x over n entries (rows of one matrix never overlap, hence restrict). Not
 * inlined: inlined into the short loops of its callers, gcc lost the restrict and left them
 * scalar (about 25 % more instructions per torque map). */
static __attribute__((noinline)) VECTOR_CLONES void axpy(Py_ssize_t n, double alpha,
                                                         const double *restrict x,
                                                         double *restrict y) {
    for (Py_ssize_t i = 0; i < n; i++) {
        y[i] += alpha * x[i];
    }
}

/* y[0 : width] += sum_p alpha_p X[p ldx : p ldx + width] over p < count, alpha_p = scale
 * coef[p coef_stride], for a width of at most COMBINE_BLOCK, with y held in a local block
 * across the whole sum: no load and store of y per row (the loop over p of a short row had
 * cost more in those than in its multiply-adds). */
#define COMBINE_BLOCK 8
static inline __attribute__((always_inline)) void combine_block(
    Py_ssize_t count, double scale, const double *coef, Py_ssize_t coef_stride, const double *X,
    Py_ssize_t ldx, int width, double *restrict y) {
    double acc[COMBINE_BLOCK];
    for (int i = 0; i < width; i++) {
        acc[i] = y[i];
    }
    for (Py_ssize_t p = 0; p < count; p++) {
        const double alpha = scale * coef[p * coef_stride];
        const double *restrict x = X + p * ldx;
        for (int i = 0; i < width; i++) {
            acc[i] += alpha * x[i];
        }
    }
    for (int i = 0; i < width; i++) {
        y[i] = acc[i];
    }
}

/* y += scale sum_p coef[p coef_stride] X[p ldx : p ldx + width] over p < count: one output
 * row from count input rows, the row operation of every triangular solve and product of
 * eq. 23. One call per output row, not one axpy call per pair of rows (a torque map made
 * ~2000 calls of 2-13 entries each, whose call and loop set-up cost more than their
 * arithmetic). The row is done in blocks of 8 entries, then one of 4, then the rest (each
 * block a constant width, so that the compiler keeps it in vector registers). y never
 * overlaps the rows it reads. Each entry of y is accumulated over p in increasing order, as
 * the axpy loops it replaces did, so the results are the same to the bit. */
static __attribute__((noinline)) VECTOR_CLONES void combine_rows(
    Py_ssize_t count, double scale, const double *coef, Py_ssize_t coef_stride, const double *X,
    Py_ssize_t ldx, Py_ssize_t width, double *restrict y) {
    switch (width) {
#define SHORT_ROW(w)                                                            \
    case w:                                                                     \
        combine_block(count, scale, coef, coef_stride, X, ldx, w, y);          \
        return;
        SHORT_ROW(1) SHORT_ROW(2) SHORT_ROW(3) SHORT_ROW(4)
        SHORT_ROW(5) SHORT_ROW(6) SHORT_ROW(7) SHORT_ROW(8)
#undef SHORT_ROW
    default:
        break;
    }
    /* Four input rows per pass over y: y[i] + a0 x0[i] + a1 x1[i] + ... is evaluated left to
     * right (no contraction in ISO C), the same additions in the same order as four passes,
     * with a quarter of the loads and stores of y. */
    Py_ssize_t p = 0;
    for (; p + 4 <= count; p += 4) {
        const double a0 = scale * coef[p * coef_stride];
        const double a1 = scale * coef[(p + 1) * coef_stride];
        const double a2 = scale * coef[(p + 2) * coef_stride];
        const double a3 = scale * coef[(p + 3) * coef_stride];
        const double *restrict x0 = X + p * ldx, *restrict x1 = x0 + ldx;
        const double *restrict x2 = x1 + ldx, *restrict x3 = x2 + ldx;
        for (Py_ssize_t i = 0; i < width; i++) {
            y[i] = y[i] + a0 * x0[i] + a1 * x1[i] + a2 * x2[i] + a3 * x3[i];
        }
    }
    for (; p < count; p++) {
        const double alpha = scale * coef[p * coef_stride];
        const double *restrict x = X + p * ldx;
        for (Py_ssize_t i = 0; i < width; i++) {
            y[i] += alpha * x[i];
        }
    }
}

/* In-place Cholesky factor L (lower) of the symmetric row-major (size x size) matrix a, both
 * triangles of which must be filled: on return the lower triangle holds L and the upper one
 * L^T. Row by row on the upper triangle, L^T_i = (a_i - sum_{j<i} L^T_ji L^T_j) / pivot, so
 * that every update is a contiguous row operation without a loop-carried dependency. Returns
 * 0, or -1 when a pivot is not positive (this includes NaN). */
static int cholesky(double *a, Py_ssize_t size) {
    for (Py_ssize_t i = 0; i < size; i++) {
        double *row_i = a + i * size;
        combine_rows(i, -1.0, a + i, size, a + i, size, size - i, row_i + i);
        if (!(row_i[i] > 0.0)) {
            return -1;
        }
        const double pivot = sqrt(row_i[i]), inv = 1.0 / pivot;
        row_i[i] = pivot;
        for (Py_ssize_t q = i + 1; q < size; q++) {
            row_i[q] *= inv;
        }
    }
    for (Py_ssize_t i = 1; i < size; i++) {
        for (Py_ssize_t j = 0; j < i; j++) {
            a[i * size + j] = a[j * size + i];
        }
    }
    return 0;
}

/* out (cols, cols) = X^T X for the row-major (rows, cols) X: the lower triangle summed row
 * by row, then mirrored. */
static void gram(const double *X, Py_ssize_t rows, Py_ssize_t cols, double *out) {
    memset(out, 0, sizeof(double) * cols * cols);
    for (Py_ssize_t a = 0; a < cols; a++) {
        combine_rows(rows, 1.0, X + a, cols, X, cols, a + 1, out + a * cols);
    }
    for (Py_ssize_t a = 0; a < cols; a++) {
        for (Py_ssize_t b = 0; b < a; b++) {
            out[b * cols + a] = out[a * cols + b];
        }
    }
}

/* X <- T^-1 X for the (size, width) row-major X, T the lower (forward) or upper (backward)
 * triangle of the (size, size) block at T with row stride ld. */
static void forward_substitution(const double *T, Py_ssize_t ld, Py_ssize_t size, double *X,
                                 Py_ssize_t width) {
    for (Py_ssize_t i = 0; i < size; i++) {
        const double *t_i = T + i * ld;
        double *x_i = X + i * width;
        combine_rows(i, -1.0, t_i, 1, X, width, width, x_i);
        const double scale = 1.0 / t_i[i];
        for (Py_ssize_t a = 0; a < width; a++) {
            x_i[a] *= scale;
        }
    }
}

static void back_substitution(const double *T, Py_ssize_t ld, Py_ssize_t size, double *X,
                              Py_ssize_t width) {
    for (Py_ssize_t i = size - 1; i >= 0; i--) {
        const double *t_i = T + i * ld;
        double *x_i = X + i * width;
        combine_rows(size - i - 1, -1.0, t_i + i + 1, 1, X + (i + 1) * width, width, width, x_i);
        const double scale = 1.0 / t_i[i];
        for (Py_ssize_t a = 0; a < width; a++) {
            x_i[a] *= scale;
        }
    }
}

/* Householder QR (LAPACK's dgeqrf conventions) of the (len, cols) matrix, cols <= len, whose
 * columns are the rows of the row-major (cols, len) V: on return row j of V holds the
 * reflector v_j (v_j[j] = 1, entries before j unused), tau its scalar factors and the upper
 * triangle of the row-major (cols, cols) R the factor R (its lower triangle is not touched). */
static void column_qr(double *V, Py_ssize_t cols, Py_ssize_t len, double *tau, double *R) {
    for (Py_ssize_t j = 0; j < cols; j++) {
        double *v = V + j * len;
        double norm2 = 0.0;
        for (Py_ssize_t i = j + 1; i < len; i++) {
            norm2 += v[i] * v[i];
        }
        const double alpha = v[j];
        if (norm2 == 0.0) {
            tau[j] = 0.0;
            R[j * cols + j] = alpha;
        } else {
            const double norm = sqrt(alpha * alpha + norm2);
            const double beta = alpha >= 0.0 ? -norm : norm;
            tau[j] = (beta - alpha) / beta;
            const double scale = 1.0 / (alpha - beta);
            for (Py_ssize_t i = j + 1; i < len; i++) {
                v[i] *= scale;
            }
            R[j * cols + j] = beta;
        }
        v[j] = 1.0;
        for (Py_ssize_t col = j + 1; col < cols; col++) {
            double *w = V + col * len;
            double dot = 0.0;
            for (Py_ssize_t i = j; i < len; i++) {
                dot += v[i] * w[i];
            }
            dot *= tau[j];
            for (Py_ssize_t i = j; i < len; i++) {
                w[i] -= dot * v[i];
            }
            R[j * cols + col] = w[j];
        }
    }
}

/* Q (len, len) = H_0 ... H_{cols-1} of column_qr, applied to the identity last reflector
 * first. */
static void form_q(const double *V, const double *tau, Py_ssize_t cols, Py_ssize_t len,
                   double *Q) {
    memset(Q, 0, sizeof(double) * len * len);
    for (Py_ssize_t i = 0; i < len; i++) {
        Q[i * len + i] = 1.0;
    }
    double dots[len];
    for (Py_ssize_t j = cols - 1; j >= 0; j--) {
        /* Q[j:, j:] -= tau v v^T Q[j:, j:] by rows: dots = tau v^T Q[j:, j:] (each entry summed
         * over the rows in order, as a column's dot product would be), then each row i of Q
         * less v[i] dots. */
        const double *v = V + j * len;
        const Py_ssize_t width = len - j;
        memset(dots, 0, sizeof(double) * width);
        combine_rows(width, 1.0, v + j, 1, Q + j * len + j, len, width, dots);
        for (Py_ssize_t col = 0; col < width; col++) {
            dots[col] *= tau[j];
        }
        for (Py_ssize_t i = j; i < len; i++) {
            axpy(width, -v[i], dots, Q + i * len + j);
        }
    }
}

/* y (len,) <- Q^T y = H_{cols-1} ... H_0 y for the reflectors of column_qr. */
static void apply_qt(const double *V, const double *tau, Py_ssize_t cols, Py_ssize_t len,
                     double *y) {
    for (Py_ssize_t j = 0; j < cols; j++) {
        const double *v = V + j * len;
        double dot = 0.0;
        for (Py_ssize_t i = j; i < len; i++) {
            dot += v[i] * y[i];
        }
        dot *= tau[j];
        for (Py_ssize_t i = j; i < len; i++) {
            y[i] -= dot * v[i];
        }
    }
}

/* The rank tolerance of wbc.linalg.RowSpaceQR.full_rank. */
#define RANK_TOL 1e-14

/* A^T = Q [R; 0] for A (6, k), k >= 6 (column_qr: V (6, k) gets the reflectors, tau their
 * factors, R the upper triangle), and y = R^-T b (R^T y = b). Returns 0, or 1 when A is rank
 * deficient or not finite (the full_rank criterion: every |R_jj| > RANK_TOL max |R_jj|;
 * y is then undefined). Shared by the QP/SOCP problem's f_u and the jerk law's A^+ b. */
static int row_space_solve(const double *A, Py_ssize_t k, const double *b, double *V,
                           double tau[6], double R[36], double y[6]) {
    memcpy(V, A, sizeof(double) * 6 * k); /* the rows of A: the columns of A^T */
    memset(R, 0, sizeof(double) * 36);
    column_qr(V, 6, k, tau, R);
    double largest = 0.0;
    for (int j = 0; j < 6; j++) {
        const double pivot = fabs(R[j * 6 + j]);
        largest = pivot > largest ? pivot : largest;
    }
    for (int j = 0; j < 6; j++) {
        if (!(fabs(R[j * 6 + j]) > RANK_TOL * largest)) { /* NaN included */
            return 1;
        }
    }
    for (int j = 0; j < 6; j++) { /* column j of R is row j of R^T */
        double value = b[j];
        for (int p = 0; p < j; p++) {
            value -= R[p * 6 + j] * y[p];
        }
        y[j] = value / R[j * 6 + j];
    }
    return 0;
}

/* The inputs, outputs and scratch of one eq. 23 map (see torque_map below). All matrices
 * are row-major; "reordered" means base first, then the joints in config order. */
typedef struct {
    Py_ssize_t nv, n, k;
    const long long *order;
    const double *mass, *jac, *bias, *jdv, *s, *posture, *s_dot, *posture_v, *kp, *kd;
    Py_ssize_t kp_step, kd_step;
    const double *given_pinv; /* Lambda^+ (n, k), or NULL: Lambda^T G^-1 */
    double *lam, *gain, *offset;
    /* scratch */
    double *L;     /* (nv, nv): Cholesky factor of M reordered (lower) and its transpose */
    double *WB;    /* (6, c): L_B^-1 [J_B^T, h_B] */
    double *P;     /* (n, c): [J_s^T, h_s] - L_sB W_B = L_s W_s, then tau_0 */
    double *lamT;  /* (n, k): W_Js = L_s^-1 P_J, then Lambda^T = L_s^-T W_Js */
    double *G;     /* (k, k): Lambda Lambda^T, then its Cholesky factor L_G */
    double *inv;   /* (k, k): L_G^-1 */
    double *D;     /* (k, c): W_BJ^T W_B - [0, J_dot v] - [0, Lambda u_0] */
    double *Y;     /* (k, c): scratch of apply_pinv */
    double *z;     /* (n, 2): L_s L_s^T [e, e_dot], then N of it */
    double *t;     /* (n, 2): L_s^T [e, e_dot] */
    double *lz;    /* (k, 2): Lambda z */
    double *v;     /* (4 n + 3 k): the columns of [e, e_dot], of z and of Lambda z, Lambda u_0 */
} Eq23;

/* out (n, m) = Lambda^+ X for X (k, m): the given Lambda^+, or Lambda^T L_G^-T L_G^-1 X.
 * Y (k, m) is scratch. */
static void apply_pinv(const Eq23 *e, const double *X, Py_ssize_t m, double *Y, double *out,
                       double scale) {
    const Py_ssize_t n = e->n, k = e->k;
    const double *coefficients = X; /* what out = (n x k) @ coefficients uses */
    const double *left = e->given_pinv;
    if (left == NULL) {
        /* Y = L_G^-T (L_G^-1 X), L_G^-1 lower triangular; out = Lambda^T Y. */
        double *half = Y + k * m;
        memset(half, 0, sizeof(double) * k * m);
        for (Py_ssize_t a = 0; a < k; a++) {
            combine_rows(a + 1, 1.0, e->inv + a * k, 1, X, m, m, half + a * m);
        }
        memset(Y, 0, sizeof(double) * k * m);
        for (Py_ssize_t a = 0; a < k; a++) {
            combine_rows(k - a, 1.0, e->inv + a * k + a, k, half + a * m, m, m, Y + a * m);
        }
        coefficients = Y;
        left = e->lamT;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        combine_rows(k, scale, left + i * k, 1, coefficients, m, m, out + i * m);
    }
}

static int eq23(const Eq23 *e) {
    const Py_ssize_t nv = e->nv, n = e->n, k = e->k, c = k + 1; /* c: columns of [J^T, h] */
    const long long *order = e->order;
    double *L = e->L, *WB = e->WB, *P = e->P, *lamT = e->lamT, *G = e->G, *inv = e->inv;
    double *D = e->D, *z = e->z, *t = e->t, *lz = e->lz;

    for (Py_ssize_t i = 0; i < nv; i++) {
        const double *mass_row = e->mass + order[i] * nv;
        for (Py_ssize_t j = i; j < nv; j++) {
            L[i * nv + j] = mass_row[order[j]];
        }
    }
    if (cholesky(L, nv) != 0) {
        return TORQUE_MAP_NOT_POSITIVE_DEFINITE;
    }
    /* [J^T, h] reordered: base rows into WB, joint rows into P. */
    for (Py_ssize_t i = 0; i < nv; i++) {
        double *row = i < 6 ? WB + i * c : P + (i - 6) * c;
        const Py_ssize_t col = order[i];
        for (Py_ssize_t a = 0; a < k; a++) {
            row[a] = e->jac[a * nv + col];
        }
        row[k] = e->bias[col];
    }
    /* W_B = L_B^-1 [J_B^T, h_B]; P = [J_s^T, h_s] - L_sB W_B. */
    forward_substitution(L, nv, 6, WB, c);
    for (Py_ssize_t i = 0; i < n; i++) {
        combine_rows(6, -1.0, L + (6 + i) * nv, 1, WB, c, c, P + i * c);
    }
    /* W_Js = L_s^-1 P_J (forward), then Lambda^T = L_s^-T W_Js (backward: L_s^T is the upper
     * triangle of the same block), in lamT. */
    for (Py_ssize_t i = 0; i < n; i++) {
        memcpy(lamT + i * k, P + i * c, sizeof(double) * k);
    }
    forward_substitution(L + 6 * nv + 6, nv, n, lamT, k);
    back_substitution(L + 6 * nv + 6, nv, n, lamT, k);
    for (Py_ssize_t a = 0; a < k; a++) {
        for (Py_ssize_t i = 0; i < n; i++) {
            e->lam[a * n + i] = lamT[i * k + a];
        }
    }
    if (e->given_pinv == NULL) {
        /* G = Lambda Lambda^T, L_G, L_G^-1 and the certificate. */
        gram(lamT, n, k, G);
        double trace = 0.0;
        for (Py_ssize_t a = 0; a < k; a++) {
            trace += G[a * k + a];
        }
        if (cholesky(G, k) != 0) {
            return TORQUE_MAP_NOT_CERTIFIED;
        }
        memset(inv, 0, sizeof(double) * k * k);
        for (Py_ssize_t j = 0; j < k; j++) {
            inv[j * k + j] = 1.0 / G[j * k + j];
            for (Py_ssize_t i = j + 1; i < k; i++) {
                double value = 0.0;
                for (Py_ssize_t p = j; p < i; p++) {
                    value -= G[i * k + p] * inv[p * k + j];
                }
                inv[i * k + j] = value / G[i * k + i];
            }
        }
        double frobenius = 0.0;
        for (Py_ssize_t i = 0; i < k * k; i++) {
            frobenius += inv[i] * inv[i];
        }
        if (!(frobenius * 1e-10 * trace < 1.0)) {
            return TORQUE_MAP_NOT_CERTIFIED;
        }
    }
    /* z = L_s L_s^T [e, e_dot]; N z = z - Lambda^+ (Lambda z); u_0 into P's last column,
     * which makes P = tau_0. Column by column (dev: e, e_dot; ze, zd: the columns of z), each
     * product row by row of L_s^T (the upper triangle u_j); then interleaved as apply_pinv
     * reads them. */
    double *dev = e->v, *dev_dot = dev + n, *ze = dev_dot + n, *zd = ze + n;
    double *lze = zd + n, *lzd = lze + k, *lu = lzd + k;
    for (Py_ssize_t i = 0; i < n; i++) {
        dev[i] = e->s[i] - e->posture[i];
        dev_dot[i] = e->s_dot[i] - e->posture_v[i];
    }
    memset(ze, 0, sizeof(double) * 2 * n);
    for (Py_ssize_t j = 0; j < n; j++) {
        const double *u_j = L + (6 + j) * nv + 6;
        t[2 * j] = dot_from(0.0, u_j + j, dev + j, n - j);
        t[2 * j + 1] = dot_from(0.0, u_j + j, dev_dot + j, n - j);
        axpy(n - j, t[2 * j], u_j + j, ze + j);
        axpy(n - j, t[2 * j + 1], u_j + j, zd + j);
    }
    memset(lze, 0, sizeof(double) * 2 * k);
    combine_rows(n, 1.0, ze, 1, lamT, k, k, lze);
    combine_rows(n, 1.0, zd, 1, lamT, k, k, lzd);
    for (Py_ssize_t i = 0; i < n; i++) {
        z[2 * i] = ze[i];
        z[2 * i + 1] = zd[i];
    }
    for (Py_ssize_t a = 0; a < k; a++) {
        lz[2 * a] = lze[a];
        lz[2 * a + 1] = lzd[a];
    }
    apply_pinv(e, lz, 2, e->Y, z, -1.0);
    double *u0 = t; /* t is free again */
    for (Py_ssize_t i = 0; i < n; i++) {
        u0[i] = -(e->kp[i * e->kp_step] * z[2 * i] + e->kd[i * e->kd_step] * z[2 * i + 1]);
        P[i * c + k] += u0[i];
    }
    /* D = task - Lambda tau_0 = W_BJ^T W_B - [0, J_dot v] - [0, Lambda u_0]: the joint rows of
     * task = W_J^T W and Lambda tau_0 (without u_0) are both W_Js^T W_s. */
    memset(D, 0, sizeof(double) * k * c);
    for (Py_ssize_t a = 0; a < k; a++) {
        combine_rows(6, 1.0, WB + a, c, WB, c, c, D + a * c);
    }
    memset(lu, 0, sizeof(double) * k);
    combine_rows(n, 1.0, u0, 1, lamT, k, k, lu);
    for (Py_ssize_t a = 0; a < k; a++) {
        D[a * c + k] -= e->jdv[a] + lu[a];
    }
    /* [-gain, offset] = tau_0 + Lambda^+ D. */
    apply_pinv(e, D, c, e->Y, P, 1.0);
    for (Py_ssize_t i = 0; i < n; i++) {
        for (Py_ssize_t a = 0; a < k; a++) {
            e->gain[i * k + a] = -P[i * c + a];
        }
        e->offset[i] = P[i * c + k];
    }
    return TORQUE_MAP_OK;
}

/* torque_map(mass_matrix, joint_v_index, jacobian, bias, jdot_v, s, posture, s_dot,
 *            posture_velocity,
 *            kp, kd, lambda_pinv) -> (status, lam, gain, offset)
 *
 * The eq. 23 map tau = gain f + offset of wbc.torques.torque_map (whose docstring derives
 * every term from the Cholesky factor L of M reordered base first, joints in config order):
 *   W = L^-1 [J^T, h];  L_s W_s = [J_s^T, h_s] - L_sB W_B;  Lambda^T = L_s^-T L_s^-1 (L_s W_Js);
 *   tau_0 = L_s W_s [-f; 1] + u_0,  u_0 = -Kp N z_e - Kd N z_edot,  z = L_s L_s^T e;
 *   [-gain, offset] = tau_0 + Lambda^+ (W_J^T W - [0, J_dot v] - Lambda tau_0)
 *                   = tau_0 + Lambda^+ (W_BJ^T W_B - [0, J_dot v + Lambda u_0]),
 * with N x = x - Lambda^+ Lambda x never formed.
 *
 * Shapes (n joints, nv = n + 6, k = 6 nc): mass_matrix (nv, nv) full symmetric, pinocchio
 * order; joint_v_index (n,) int64: the velocity index of each joint in config order, in
 * [6, nv) (the base's are 0..5: the reordering is base first, then the joints in config
 * order); jacobian (k, nv); bias (nv,); jdot_v (k,); s, posture, s_dot,
 * posture_velocity (n,); kp, kd (n,) or (1,); outputs (new arrays) lam (k, n), gain (n, k),
 * offset (n,); lambda_pinv: None (Lambda^+ = Lambda^T (Lambda Lambda^T)^-1, certified below)
 * or a given (n, k) Lambda^+.
 *
 * Returns 0; 1 when M is not positive definite or not finite (outputs undefined); 2 when the
 * Cholesky certificate of Lambda's full row rank fails (only lam written: the caller computes
 * Lambda^+ and calls again with it). The certificate is
 * ||L_G^-1||_F^2 * 1e-10 * trace(G) < 1 for G = Lambda Lambda^T = L_G L_G^T, which implies
 * lambda_min(G) > 1e-10 lambda_max(G).
 */
static PyObject *torque_map(PyObject *Py_UNUSED(module), PyObject *const *args,
                            Py_ssize_t nargs) {
    enum { M_, ORDER, JAC, BIAS, JDV, S, POSTURE, SDOT, POSTURE_V, KP, KD, PINV, COUNT };
    PyObject *objs[COUNT];
    if (!unpack_args("torque_map", args, nargs, "OOOOOOOOOOOO", &objs[0], &objs[1], &objs[2],
                     &objs[3], &objs[4], &objs[5], &objs[6], &objs[7], &objs[8], &objs[9],
                     &objs[10], &objs[11])) {
        return NULL;
    }
    Buffer b[COUNT];
    memset(b, 0, sizeof(b));
    Outputs out = {.count = 0};
    double *scratch = NULL;
    long long *order = NULL; /* velocity indices of the base (0..5), then of the joints */
    PyObject *result = NULL;

    if (get_buffer(objs[ORDER], &b[ORDER], "joint_v_index", 'q', -1, 0) != 0) goto done;
    const Py_ssize_t n = b[ORDER].size, nv = n + 6;
    if (n < 1) {
        PyErr_SetString(PyExc_ValueError, "joint_v_index must have at least one entry");
        goto done;
    }
    if (get_buffer(objs[M_], &b[M_], "mass_matrix", 'd', nv * nv, 0) != 0) goto done;
    if (get_buffer(objs[JAC], &b[JAC], "jacobian", 'd', -1, 0) != 0) goto done;
    const Py_ssize_t k = b[JAC].size / nv;
    if (k < 1 || k * nv != b[JAC].size) {
        PyErr_SetString(PyExc_ValueError, "jacobian must have shape (k, nv), k >= 1");
        goto done;
    }
    if (get_buffer(objs[BIAS], &b[BIAS], "bias", 'd', nv, 0) != 0 ||
        get_buffer(objs[JDV], &b[JDV], "jdot_v", 'd', k, 0) != 0 ||
        get_buffer(objs[S], &b[S], "s", 'd', n, 0) != 0 ||
        get_buffer(objs[POSTURE], &b[POSTURE], "posture", 'd', n, 0) != 0 ||
        get_buffer(objs[SDOT], &b[SDOT], "s_dot", 'd', n, 0) != 0 ||
        get_buffer(objs[POSTURE_V], &b[POSTURE_V], "posture_velocity", 'd', n, 0) != 0 ||
        get_buffer(objs[KP], &b[KP], "kp", 'd', -1, 0) != 0 ||
        get_buffer(objs[KD], &b[KD], "kd", 'd', -1, 0) != 0 ||
        (objs[PINV] != Py_None &&
         get_buffer(objs[PINV], &b[PINV], "lambda_pinv", 'd', n * k, 0) != 0)) {
        goto done;
    }
    if ((b[KP].size != 1 && b[KP].size != n) || (b[KD].size != 1 && b[KD].size != n)) {
        PyErr_SetString(PyExc_ValueError, "kp and kd must have 1 or n elements");
        goto done;
    }
    const long long *joint_v_index = (const long long *)b[ORDER].data;
    order = malloc(sizeof(long long) * nv);
    if (order == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t i = 0; i < nv; i++) {
        order[i] = i < 6 ? i : joint_v_index[i - 6];
        if (order[i] < (i < 6 ? 0 : 6) || order[i] >= nv) {
            PyErr_SetString(PyExc_ValueError, "joint_v_index has an index out of [6, nv)");
            goto done;
        }
    }
    const Py_ssize_t c = k + 1;
    double *lam = new_output(&out, k, n), *gain = new_output(&out, n, k);
    double *offset = new_output(&out, n, -1);
    scratch = malloc(sizeof(double) * (nv * nv + 6 * c + n * c + n * k + 2 * k * k + 3 * k * c +
                                       4 * n + 2 * k + 4 * n + 3 * k));
    if (lam == NULL || gain == NULL || offset == NULL || scratch == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    Eq23 e = {
        .nv = nv, .n = n, .k = k, .order = order,
        .mass = DATA(b[M_]), .jac = DATA(b[JAC]), .bias = DATA(b[BIAS]), .jdv = DATA(b[JDV]),
        .s = DATA(b[S]), .posture = DATA(b[POSTURE]), .s_dot = DATA(b[SDOT]),
        .posture_v = DATA(b[POSTURE_V]), .kp = DATA(b[KP]), .kd = DATA(b[KD]),
        .kp_step = b[KP].size == 1 ? 0 : 1, .kd_step = b[KD].size == 1 ? 0 : 1,
        .given_pinv = b[PINV].data != NULL ? DATA(b[PINV]) : NULL,
        .lam = lam, .gain = gain, .offset = offset,
    };
    e.L = scratch;
    e.WB = e.L + nv * nv;
    e.P = e.WB + 6 * c;
    e.lamT = e.P + n * c;
    e.G = e.lamT + n * k;
    e.inv = e.G + k * k;
    e.D = e.inv + k * k;
    e.Y = e.D + k * c;   /* (2k, c): apply_pinv's two halves */
    e.z = e.Y + 2 * k * c;
    e.t = e.z + 2 * n;
    e.lz = e.t + 2 * n;
    e.v = e.lz + 2 * k;
    result = pack_outputs(&out, eq23(&e));
done:
    free(order);
    free(scratch);
    release_outputs(&out);
    release(b, COUNT);
    return result;
}

/* Copy a (3, 3) float64 array of any strides (pinocchio's rotations are column-major) into
 * row-major out. */
static int read_rotation(PyObject *obj, double out[9]) {
    Strided m;
    if (get_strided(obj, &m) != 0) {
        PyErr_SetString(PyExc_ValueError, "rotation must be a (3, 3) float64 array");
        return -1;
    }
    const int ok = m.ndim == 2 && m.rows == 3 && m.cols == 3;
    if (ok) {
        for (int i = 0; i < 3; i++) {
            for (int j = 0; j < 3; j++) {
                out[3 * i + j] = AT(m, i, j);
            }
        }
    }
    strided_release(&m);
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "rotation must be a (3, 3) float64 array");
        return -1;
    }
    return 0;
}

/* out = a S(x), all (3, 3) row-major; S(x) y = x cross y. */
static void times_skew(const double a[9], const double x[3], double out[9]) {
    for (int i = 0; i < 3; i++) {
        const double *row = a + 3 * i;
        out[3 * i + 0] = row[1] * x[2] - row[2] * x[1];
        out[3 * i + 1] = row[2] * x[0] - row[0] * x[2];
        out[3 * i + 2] = row[0] * x[1] - row[1] * x[0];
    }
}

/* out = S(x) a. */
static void skew_times(const double x[3], const double a[9], double out[9]) {
    for (int j = 0; j < 3; j++) {
        const double a0 = a[j], a1 = a[3 + j], a2 = a[6 + j];
        out[j] = x[1] * a2 - x[2] * a1;
        out[3 + j] = x[2] * a0 - x[0] * a2;
        out[6 + j] = x[0] * a1 - x[1] * a0;
    }
}

/* A_k of eq. 16 for a sole wrench and its time derivative (wbc.robot.model.FootState):
 *   A_k = [[R, 0], [S(d) R, R]],  d = p - c (the dual action of the sole pose seen from a
 *   world-aligned frame at the CoM);
 *   A_k_dot = A_k [[S(w), 0], [S(u), S(w)]] = [[R S(w), 0], [S(d) R S(w) + R S(u), R S(w)]],
 *   with the sole twist (v, w) in sole axes and u = v - R^T c_dot. R row-major; a_k and
 *   a_k_dot (6, 6) row-major outputs. */
static void momentum_maps(const double R[9], const double p[3], const double com[3],
                          const double twist[6], const double com_v[3], double *a_k,
                          double *a_k_dot) {
    const double d[3] = {p[0] - com[0], p[1] - com[1], p[2] - com[2]};
    double u[3];
    for (int i = 0; i < 3; i++) {
        u[i] = twist[i] - (R[i] * com_v[0] + R[3 + i] * com_v[1] + R[6 + i] * com_v[2]);
    }
    double dR[9], RSw[9], dRSw[9], RSu[9];
    skew_times(d, R, dR);
    times_skew(R, twist + 3, RSw);
    skew_times(d, RSw, dRSw);
    times_skew(R, u, RSu);
    for (int i = 0; i < 3; i++) {
        double *top = a_k + 6 * i, *bottom = a_k + 6 * (i + 3);
        double *top_dot = a_k_dot + 6 * i, *bottom_dot = a_k_dot + 6 * (i + 3);
        for (int j = 0; j < 3; j++) {
            top[j] = R[3 * i + j];
            top[3 + j] = 0.0;
            bottom[j] = dR[3 * i + j];
            bottom[3 + j] = R[3 * i + j];
            top_dot[j] = RSw[3 * i + j];
            top_dot[3 + j] = 0.0;
            bottom_dot[j] = dRSw[3 * i + j] + RSu[3 * i + j];
            bottom_dot[3 + j] = RSw[3 * i + j];
        }
    }
}

/* out = M^-1 m for the pose M = (R, p) and the spatial motion m = (linear, angular), as
 * pinocchio's SE3.actInv: (R^T (linear - p x angular), R^T angular). */
static void motion_act_inv(const double R[9], const double p[3], const double m[6],
                           double out[6]) {
    const double *lin = m, *ang = m + 3;
    const double shifted[3] = {lin[0] - (p[1] * ang[2] - p[2] * ang[1]),
                               lin[1] - (p[2] * ang[0] - p[0] * ang[2]),
                               lin[2] - (p[0] * ang[1] - p[1] * ang[0])};
    for (int i = 0; i < 3; i++) {
        out[i] = R[i] * shifted[0] + R[3 + i] * shifted[1] + R[6 + i] * shifted[2];
        out[3 + i] = R[i] * ang[0] + R[3 + i] * ang[1] + R[6 + i] * ang[2];
    }
}

/* One sole frame's FootState (for snapshot_terms): the source is the frame's
 * wbc.robot.model._FrameSource, the tuple (joint_rotation, joint_translation, joint_velocity,
 * joint_acceleration_gf, gravity, joint_jacobians, placement, columns); com and com_velocity
 * are the snapshot's. The FootState from pinocchio's joint-level results (crba in WORLD convention
 * and nonLinearEffects, see wbc.robot.model.RobotModel.snapshot), with the formulas of
 * pinocchio's frame functions:
 *   oMf = oMi X (X = (R_X, p_X): the frame's placement in its parent joint);
 *   a_i = a_gf_i - (R_i^T (0, 0, gravity), 0): nonLinearEffects propagates the spatial
 *   acceleration a_gf with the base accelerated upwards by gravity (its a_gf_0 = -g), a pure
 *   linear term that every joint sees rotated into its axes; a_i at zero joint acceleration
 *   is J_dot v (what forwardKinematics(q, v, 0) puts in data.a);
 *   twist = X.actInv(v_i), jdot_v = X.actInv(a_i) (LOCAL: data.v, data.a_gf are in joint
 *   axes);
 *   jacobian[:, c] = oMf.actInv(J_world[:, c]) for the columns c of the joints that support
 *   the frame, zero elsewhere (LOCAL; data.J is in world axes about the world origin);
 *   a_k, a_k_dot: the maps of eq. 16 (momentum_maps).
 * Shapes: joint_rotation (3, 3) and joint_jacobians (6, nv), any strides; joint_translation,
 * com, com_velocity (3,); joint_velocity, joint_acceleration_gf (6,); gravity the magnitude
 * of the model's gravity (m/s^2, along -z); placement (12,) = R_X
 * row-major then p_X; columns int64 in [0, nv). Adds to out new arrays (the fields of
 * wbc.robot.model.FootState, in its order): rotation (3, 3), position (3,), jacobian (6, nv),
 * jdot_v, twist (6,), a_k, a_k_dot (6, 6). Returns 0, or -1 with an exception set.
 */
static int foot_terms(PyObject *source, const double *com, const double *com_velocity,
                      Outputs *out) {
    enum { JT_, JV_, JA_, PL_, COLS_, COUNT };
    static const char *names[COUNT] = {"joint_translation", "joint_velocity",
                                       "joint_acceleration_gf", "placement", "columns"};
    if (!PyTuple_Check(source) || PyTuple_GET_SIZE(source) != 8) {
        PyErr_SetString(PyExc_ValueError, "a frame source must be a _FrameSource (8 fields)");
        return -1;
    }
    PyObject *objs[COUNT] = {PyTuple_GET_ITEM(source, 1), PyTuple_GET_ITEM(source, 2),
                             PyTuple_GET_ITEM(source, 3), PyTuple_GET_ITEM(source, 6),
                             PyTuple_GET_ITEM(source, 7)};
    const double gravity = PyFloat_AsDouble(PyTuple_GET_ITEM(source, 4));
    if (gravity == -1.0 && PyErr_Occurred()) {
        return -1;
    }
    double Ri[9];
    if (read_rotation(PyTuple_GET_ITEM(source, 0), Ri) != 0) {
        return -1;
    }
    Strided jw;
    if (get_strided(PyTuple_GET_ITEM(source, 5), &jw) != 0) {
        PyErr_SetString(PyExc_ValueError, "joint_jacobians must be a (6, nv) float64 array");
        return -1;
    }
    Buffer b[COUNT];
    memset(b, 0, sizeof(b));
    int status = -1;
    const Py_ssize_t nv = jw.cols;
    if (jw.ndim != 2 || jw.rows != 6) {
        PyErr_SetString(PyExc_ValueError, "joint_jacobians must be a (6, nv) float64 array");
        goto done;
    }
    const Py_ssize_t sizes[COUNT] = {3, 6, 6, 12, -1};
    for (int i = 0; i < COUNT; i++) {
        if (get_buffer(objs[i], &b[i], names[i], i == COLS_ ? 'q' : 'd', sizes[i], 0) != 0) {
            goto done;
        }
    }
    const long long *columns = (const long long *)b[COLS_].data;
    const Py_ssize_t n_columns = b[COLS_].size;
    for (Py_ssize_t c = 0; c < n_columns; c++) {
        if (columns[c] < 0 || columns[c] >= nv) {
            PyErr_Format(PyExc_ValueError, "columns[%zd] = %lld is not in [0, %zd)", c,
                         columns[c], nv);
            goto done;
        }
    }
    /* in the order of FootState's fields */
    double *R = new_output(out, 3, 3), *p = new_output(out, 3, -1);
    double *jac = new_output(out, 6, nv), *jdot_v = new_output(out, 6, -1);
    double *twist = new_output(out, 6, -1), *a_k = new_output(out, 6, 6);
    double *a_k_dot = new_output(out, 6, 6);
    if (R == NULL || p == NULL || jac == NULL || jdot_v == NULL || twist == NULL ||
        a_k == NULL || a_k_dot == NULL) {
        goto done;
    }
    const double *pi = DATA(b[JT_]), *placement = DATA(b[PL_]);
    const double *Rx = placement, *px = placement + 9;
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            R[3 * i + j] =
                Ri[3 * i] * Rx[j] + Ri[3 * i + 1] * Rx[3 + j] + Ri[3 * i + 2] * Rx[6 + j];
        }
        p[i] = Ri[3 * i] * px[0] + Ri[3 * i + 1] * px[1] + Ri[3 * i + 2] * px[2] + pi[i];
    }
    motion_act_inv(Rx, px, DATA(b[JV_]), twist);
    const double *a_gf = DATA(b[JA_]);
    double drift[6];
    for (int i = 0; i < 3; i++) {
        drift[i] = a_gf[i] - gravity * Ri[6 + i]; /* (R_i^T e_z)_i = R_i[2][i] */
        drift[3 + i] = a_gf[3 + i];
    }
    motion_act_inv(Rx, px, drift, jdot_v);
    memset(jac, 0, sizeof(double) * 6 * nv);
    for (Py_ssize_t c = 0; c < n_columns; c++) {
        const Py_ssize_t col = (Py_ssize_t)columns[c];
        double column[6], local[6];
        for (int i = 0; i < 6; i++) {
            column[i] = AT(jw, i, col);
        }
        motion_act_inv(R, p, column, local);
        for (int i = 0; i < 6; i++) {
            jac[i * nv + col] = local[i];
        }
    }
    momentum_maps(R, p, com, twist, com_velocity, a_k, a_k_dot);
    status = 0;
done:
    strided_release(&jw);
    release(b, COUNT);
    return status;
}

/* Return codes of wrench_problem. */
#define PROBLEM_OK 0
#define PROBLEM_RANK_DEFICIENT 1
#define PROBLEM_SINGULAR 2
#define PROBLEM_NOT_FINITE 3

/* Whether every x[i] is finite: x - x is 0 for a finite x and NaN otherwise, so the sum cannot
 * overflow (a sum of the x themselves would, for finite x near DBL_MAX). */
static int all_finite(const double *x, Py_ssize_t n) {
    double sum = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        sum += x[i] - x[i];
    }
    return sum == 0.0;
}

/* wrench_problem(momentum_map, target, gain, torque_offset, eps, nullspace_reg, constraints,
 *                bound) -> (status, offset, basis, cost_matrix, cost_vector, hessian, gradient,
 *                           rows, row_bound)
 *
 * The centred least-squares problem of wbc.backends.wrench_problem (whose module docstring
 * derives it) and the data a solver needs, in one call:
 *   one foot (k = 6):  Z = 1, f_p = 0, L = [A; sqrt(eps) 1], l = [-b; 0];
 *   more feet:         A^T = Q [R; 0] (Householder, LAPACK's dgeqrf conventions), Z = Q_2,
 *                      f_p = Q_1 R^-T b, L = [Theta Z; sqrt(reg) 1], l = [Theta f_p + theta; 0];
 *   centring:          x_u = -(L^T L)^-1 L^T l (Cholesky), f_u = f_p + Z x_u, l <- l + L x_u;
 *   solver data:       H = L^T L, g = L^T l (~0), rows = C Z, row_bound = d - C f_u.
 *
 * Shapes (k = 6 nc, nx = 6 for one foot, k - 6 otherwise, n joints, m constraint rows):
 * momentum_map (6, k); target (6,); gain (n, k); torque_offset (n,); constraints (m, k);
 * bound (m,); outputs (new arrays) offset (k,), basis (k, nx), cost_matrix (r, nx) and
 * cost_vector (r,)
 * with r = 12 for one foot and n + nx otherwise, hessian (nx, nx), gradient (nx,),
 * rows (m, nx), row_bound (m,).
 *
 * Returns 0; 1 when A does not have full row rank (min |R_jj| <= 1e-14 max |R_jj|; nothing
 * usable written); 2 when L^T L is not positive definite (a zero regulariser at a singular
 * configuration): then only offset = f_p, basis, cost_matrix and the uncentred cost_vector are
 * written and the caller centres with a minimum-norm least-squares solve; 3 when A, b, Theta
 * or theta is not finite (checked first, nothing written).
 */
static PyObject *wrench_problem(PyObject *Py_UNUSED(module), PyObject *const *args,
                                Py_ssize_t nargs) {
    enum { A_, TARGET, GAIN, TOFFSET, CMAT, BOUND, COUNT };
    PyObject *objs[COUNT];
    double eps, reg;
    if (!unpack_args("wrench_problem", args, nargs, "OOOOddOO", &objs[A_], &objs[TARGET],
                     &objs[GAIN], &objs[TOFFSET], &eps, &reg, &objs[CMAT], &objs[BOUND])) {
        return NULL;
    }
    Buffer b[COUNT];
    memset(b, 0, sizeof(b));
    Outputs out = {.count = 0};
    double *scratch = NULL;
    PyObject *result = NULL;
    if (get_buffer(objs[A_], &b[A_], "momentum_map", 'd', -1, 0) != 0) goto done;
    const Py_ssize_t k = b[A_].size / 6;
    if (k < 6 || k % 6 != 0 || 6 * k != b[A_].size) {
        PyErr_SetString(PyExc_ValueError, "momentum_map must have shape (6, 6 nc), nc >= 1");
        goto done;
    }
    const int one_foot = k == 6;
    const Py_ssize_t nx = one_foot ? 6 : k - 6;
    if (get_buffer(objs[TOFFSET], &b[TOFFSET], "torque_offset", 'd', -1, 0) != 0) goto done;
    const Py_ssize_t n = b[TOFFSET].size;
    if (get_buffer(objs[CMAT], &b[CMAT], "constraints", 'd', -1, 0) != 0) goto done;
    const Py_ssize_t m = b[CMAT].size / k;
    if (m * k != b[CMAT].size) {
        PyErr_SetString(PyExc_ValueError, "constraints must have shape (m, 6 nc)");
        goto done;
    }
    const Py_ssize_t r = one_foot ? 12 : n + nx;
    if (get_buffer(objs[TARGET], &b[TARGET], "target", 'd', 6, 0) != 0 ||
        get_buffer(objs[GAIN], &b[GAIN], "gain", 'd', n * k, 0) != 0 ||
        get_buffer(objs[BOUND], &b[BOUND], "bound", 'd', m, 0) != 0) {
        goto done;
    }
    if (!(eps >= 0.0) || !(reg >= 0.0)) {
        PyErr_SetString(PyExc_ValueError, "eps and nullspace_reg must be >= 0");
        goto done;
    }
    const double *A = DATA(b[A_]), *target = DATA(b[TARGET]), *gain = DATA(b[GAIN]);
    const double *theta = DATA(b[TOFFSET]), *C = DATA(b[CMAT]), *d = DATA(b[BOUND]);
    double *offset = new_output(&out, k, -1), *Z = new_output(&out, k, nx);
    double *L = new_output(&out, r, nx), *l = new_output(&out, r, -1);
    double *H = new_output(&out, nx, nx), *g = new_output(&out, nx, -1);
    double *rows = new_output(&out, m, nx), *row_bound = new_output(&out, m, -1);
    if (row_bound == NULL || rows == NULL || g == NULL || H == NULL || l == NULL || L == NULL ||
        Z == NULL || offset == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    /* scratch: V (6, k) Householder vectors (row j = v_j over entries j..k-1), Q (k, k),
     * y (6), chol (nx, nx), x (nx) */
    scratch = malloc(sizeof(double) * (6 * k + k * k + 6 + nx * nx + nx));
    if (scratch == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    double *V = scratch, *Q = V + 6 * k, *y = Q + k * k, *chol = y + 6, *x = chol + nx * nx;
    int status = PROBLEM_OK;
    if (!all_finite(A, 6 * k) || !all_finite(target, 6) || !all_finite(gain, n * k) ||
        !all_finite(theta, n)) {
        status = PROBLEM_NOT_FINITE;
        goto finish;
    }
    const double weight = sqrt(one_foot ? eps : reg);

    memset(L, 0, sizeof(double) * r * nx);
    memset(l, 0, sizeof(double) * r);
    memset(Z, 0, sizeof(double) * k * nx);
    if (one_foot) {
        for (Py_ssize_t i = 0; i < 6; i++) {
            Z[i * 6 + i] = 1.0;
            offset[i] = 0.0;
            memcpy(L + i * 6, A + i * 6, sizeof(double) * 6);
            l[i] = -target[i];
        }
    } else {
        /* A^T = Q [R; 0], y = R^-T b; f_p = Q_1 y; Z = Q_2. */
        double R[36], tau[6];
        if (row_space_solve(A, k, target, V, tau, R, y) != 0) {
            status = PROBLEM_RANK_DEFICIENT;
            goto finish;
        }
        form_q(V, tau, 6, k, Q);
        for (Py_ssize_t i = 0; i < k; i++) {
            double value = 0.0;
            for (Py_ssize_t j = 0; j < 6; j++) {
                value += Q[i * k + j] * y[j];
            }
            offset[i] = value;
            memcpy(Z + i * nx, Q + i * k + 6, sizeof(double) * nx);
        }
        /* L = [Theta Z; weight 1], l = [Theta f_p + theta; 0]. */
        for (Py_ssize_t i = 0; i < n; i++) {
            const double *gain_i = gain + i * k;
            double *L_i = L + i * nx;
            combine_rows(k, 1.0, gain_i, 1, Z, nx, nx, L_i);
            l[i] = dot_from(theta[i], gain_i, offset, k);
        }
    }
    const Py_ssize_t data_rows = r - nx;
    for (Py_ssize_t i = 0; i < nx; i++) {
        L[(data_rows + i) * nx + i] = weight;
    }
    /* H = L^T L, g = L^T l. */
    gram(L, r, nx, H);
    memset(g, 0, sizeof(double) * nx);
    for (Py_ssize_t i = 0; i < r; i++) {
        axpy(nx, l[i], L + i * nx, g);
    }
    memcpy(chol, H, sizeof(double) * nx * nx);
    if (cholesky(chol, nx) != 0) {
        status = PROBLEM_SINGULAR;
        goto finish;
    }
    /* x_u = -(L_H L_H^T)^-1 g (cholesky leaves L_H^T in the upper triangle). */
    for (Py_ssize_t i = 0; i < nx; i++) {
        x[i] = -g[i];
    }
    forward_substitution(chol, nx, nx, x, 1);
    back_substitution(chol, nx, nx, x, 1);
    /* Centre: f_u = f_p + Z x_u, l <- l + L x_u, then g = L^T l. */
    for (Py_ssize_t i = 0; i < k; i++) {
        const double *Z_i = Z + i * nx;
        for (Py_ssize_t a = 0; a < nx; a++) {
            offset[i] += Z_i[a] * x[a];
        }
    }
    memset(g, 0, sizeof(double) * nx);
    for (Py_ssize_t i = 0; i < r; i++) {
        const double *L_i = L + i * nx;
        const double value = dot_from(l[i], L_i, x, nx);
        l[i] = value;
        axpy(nx, value, L_i, g);
    }
    /* rows = C Z, row_bound = d - C f_u. */
    memset(rows, 0, sizeof(double) * m * nx);
    for (Py_ssize_t i = 0; i < m; i++) {
        const double *C_i = C + i * k;
        double *rows_i = rows + i * nx;
        double value = d[i];
        for (Py_ssize_t a = 0; a < k; a++) {
            if (C_i[a] != 0.0) {
                axpy(nx, C_i[a], Z + a * nx, rows_i);
                value -= C_i[a] * offset[a];
            }
        }
        row_bound[i] = value;
    }
finish:
    result = pack_outputs(&out, status);
done:
    free(scratch);
    release_outputs(&out);
    release(b, COUNT);
    return result;
}

/* stationarity(hessian, gradient, rows, x, duals) -> float
 *
 * Relative KKT stationarity residual of min 0.5 x^T H x + g^T x s.t. b - rows x in K
 * (wbc.backends.wrench_problem.stationarity):
 *   ||H x + g + rows^T z||_inf / max(1, ||H x||_inf, ||rows^T z||_inf).
 * Shapes: hessian (nx, nx), gradient (nx,), rows (m, nx), x (nx,), duals (m,). NaN anywhere
 * gives NaN.
 */
static PyObject *stationarity(PyObject *Py_UNUSED(module), PyObject *const *args,
                              Py_ssize_t nargs) {
    enum { H_, G_, ROWS_, X_, Z_, COUNT };
    PyObject *objs[COUNT];
    if (!unpack_args("stationarity", args, nargs, "OOOOO", &objs[H_], &objs[G_], &objs[ROWS_],
                     &objs[X_], &objs[Z_])) {
        return NULL;
    }
    Buffer b[COUNT];
    memset(b, 0, sizeof(b));
    PyObject *result = NULL;
    double *work = NULL;
    if (get_buffer(objs[X_], &b[X_], "x", 'd', -1, 0) != 0) goto done;
    const Py_ssize_t nx = b[X_].size;
    if (get_buffer(objs[Z_], &b[Z_], "duals", 'd', -1, 0) != 0) goto done;
    const Py_ssize_t m = b[Z_].size;
    if (get_buffer(objs[H_], &b[H_], "hessian", 'd', nx * nx, 0) != 0 ||
        get_buffer(objs[G_], &b[G_], "gradient", 'd', nx, 0) != 0 ||
        get_buffer(objs[ROWS_], &b[ROWS_], "rows", 'd', m * nx, 0) != 0) {
        goto done;
    }
    const double *H = DATA(b[H_]), *g = DATA(b[G_]), *rows = DATA(b[ROWS_]);
    const double *x = DATA(b[X_]), *z = DATA(b[Z_]);
    work = calloc(2 * (size_t)nx + 1, sizeof(double));
    if (work == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    double *curvature = work, *reaction = work + nx;
    for (Py_ssize_t i = 0; i < nx; i++) {
        curvature[i] = dot_from(0.0, H + i * nx, x, nx);
    }
    for (Py_ssize_t r = 0; r < m; r++) {
        axpy(nx, z[r], rows + r * nx, reaction);
    }
    double scale = 1.0, residual = 0.0;
    int nan_seen = 0;
    for (Py_ssize_t i = 0; i < nx; i++) {
        const double total = fabs(curvature[i] + g[i] + reaction[i]);
        nan_seen |= isnan(total);
        residual = total > residual ? total : residual;
        scale = fabs(curvature[i]) > scale ? fabs(curvature[i]) : scale;
        scale = fabs(reaction[i]) > scale ? fabs(reaction[i]) : scale;
    }
    result = PyFloat_FromDouble(nan_seen ? NAN : residual / scale);
done:
    free(work);
    release(b, COUNT);
    return result;
}

/* momentum_rate(momentum, com, com_velocity, com_ref, com_velocity_ref, com_acceleration_ref,
 *               angular_ref, angular_rate_ref, kp_com, kd_com, kp_angular, ki_angular,
 *               integral, mass, gravity, dt) -> (rate, error, wrench)
 *
 * One step of wbc.tasks.MomentumTask (whose docstring gives the law):
 *   error = H - (m x_dot_d, L_d);  integral += error_ang dt;
 *   rate_lin = m (x_ddot_d - Kp (x - x_d) - Kd (x_dot - x_dot_d));
 *   rate_ang = L_dot_d - Kp_ang error_ang - Ki_ang integral;
 *   wrench = rate + (0, 0, m gravity, 0, 0, 0).
 * Shapes: momentum (6,); everything else (3,); integral is updated in place; rate, error,
 * wrench (6,) new arrays.
 */
static PyObject *momentum_rate(PyObject *Py_UNUSED(module), PyObject *const *args,
                               Py_ssize_t nargs) {
    enum { H_, X_, XD_, XR_, XDR_, XDDR_, LR_, LDR_, KP_, KD_, KPA_, KIA_, INT_, COUNT };
    static const char *names[COUNT] = {
        "momentum", "com", "com_velocity", "com_ref", "com_velocity_ref",
        "com_acceleration_ref", "angular_ref", "angular_rate_ref", "kp_com", "kd_com",
        "kp_angular", "ki_angular", "integral"};
    PyObject *objs[COUNT];
    double mass, gravity, dt;
    if (!unpack_args("momentum_rate", args, nargs, "OOOOOOOOOOOOOddd", &objs[H_], &objs[X_],
                     &objs[XD_], &objs[XR_], &objs[XDR_], &objs[XDDR_], &objs[LR_], &objs[LDR_],
                     &objs[KP_], &objs[KD_], &objs[KPA_], &objs[KIA_], &objs[INT_], &mass,
                     &gravity, &dt)) {
        return NULL;
    }
    Buffer b[COUNT];
    memset(b, 0, sizeof(b));
    Outputs out = {.count = 0};
    PyObject *result = NULL;
    for (int i = 0; i < COUNT; i++) {
        if (get_buffer(objs[i], &b[i], names[i], 'd', i == H_ ? 6 : 3, i == INT_) != 0) {
            goto done;
        }
    }
    const double *H = DATA(b[H_]), *x = DATA(b[X_]), *xd = DATA(b[XD_]), *xr = DATA(b[XR_]);
    const double *xdr = DATA(b[XDR_]), *xddr = DATA(b[XDDR_]), *lr = DATA(b[LR_]);
    const double *ldr = DATA(b[LDR_]), *kp = DATA(b[KP_]), *kd = DATA(b[KD_]);
    const double *kpa = DATA(b[KPA_]), *kia = DATA(b[KIA_]);
    double *integral = DATA(b[INT_]);
    double *rate = new_output(&out, 6, -1), *error = new_output(&out, 6, -1);
    double *wrench = new_output(&out, 6, -1);
    if (rate == NULL || error == NULL || wrench == NULL) goto done;
    for (int i = 0; i < 3; i++) {
        error[i] = H[i] - mass * xdr[i];
        error[3 + i] = H[3 + i] - lr[i];
        integral[i] += error[3 + i] * dt;
        rate[i] = mass * (xddr[i] - kp[i] * (x[i] - xr[i]) - kd[i] * (xd[i] - xdr[i]));
        rate[3 + i] = ldr[i] - kpa[i] * error[3 + i] - kia[i] * integral[i];
    }
    for (int i = 0; i < 6; i++) {
        wrench[i] = rate[i] + (i == 2 ? mass * gravity : 0.0);
    }
    result = pack_outputs(&out, -1);
done:
    release_outputs(&out);
    release(b, COUNT);
    return result;
}

/* Return codes of jerk_rate. */
#define JERK_OK 0
#define JERK_DECLINED 1

/* Columns of the per-contact constants of contact_wrenches, as wbc.parametrization packs them. */
enum { C_MU, C_MU_Z, C_FZ_MIN, C_DX, C_DX0, C_DY, C_DY0, C_XMIN, C_XMAX, C_YMIN, C_YMAX,
       C_COUNT };

/* The constants of wbc.parametrization: below SMALL_R the radial gradient uses its series;
 * TINY guards tanh(r) / r at r = 0. */
#define SMALL_R 0.05
#define TINY 1e-300

/* sech^2(x) = 1 - tanh^2(x) without cancellation (wbc.parametrization._sech2). */
static double sech2(double x) {
    const double e = exp(-2.0 * fabs(x));
    return 4.0 * e / ((1.0 + e) * (1.0 + e));
}

static double clamp(double x, double low, double high) {
    return fmin(fmax(x, low), high);
}

/* phi and the 13 gradient entries of one contact (wbc.parametrization._contact_terms, whose
 * formulas and operation order this follows so that both agree to the last bit where libm
 * does). f (6,); block: the contact's (6, 6) block of Phi, row stride ld, or NULL. */
static void contact_terms(const double *x, const double *c, int radial, double *f,
                          double *block, Py_ssize_t ld) {
    const double e3 = exp(x[2]);
    const double F = e3 + c[C_FZ_MIN];
    const double muF = c[C_MU] * F;
    const double t4 = tanh(x[3]), t5 = tanh(x[4]), t6 = tanh(x[5]);
    const double cop_y = clamp(c[C_DY] * t4 + c[C_DY0], c[C_YMIN], c[C_YMAX]);
    const double cop_x = clamp(c[C_DX] * t5 + c[C_DX0], c[C_XMIN], c[C_XMAX]);
    double a = 0.0, b = 0.0, rP = 0.0, rQ = 0.0, P = 0.0, Q = 0.0, r = 0.0, g = 0.0;
    if (radial) {
        r = hypot(x[0], x[1]);
        const double rs = fmax(r, TINY);
        g = tanh(rs) / rs;
        f[0] = muF * g * x[0];
        f[1] = muF * g * x[1];
    } else {
        a = tanh(x[0]);
        b = tanh(x[1]);
        P = 1.0 + a * a;
        Q = 1.0 + b * b;
        rP = 1.0 / sqrt(P);
        rQ = 1.0 / sqrt(Q);
        f[0] = muF * a * rQ;
        f[1] = muF * b * rP;
    }
    f[2] = F;
    f[3] = cop_y * F;
    f[4] = -cop_x * F;
    f[5] = c[C_MU_Z] * t6 * F;
    if (block == NULL) {
        return;
    }
    double *row0 = block, *row1 = block + ld, *row2 = block + 2 * ld, *row3 = block + 3 * ld;
    double *row4 = block + 4 * ld, *row5 = block + 5 * ld;
    if (radial) {
        double j11, j12, j22;
        if (r < SMALL_R) {
            const double r2 = r * r;
            const double h =
                -2.0 / 3.0 +
                r2 * (8.0 / 15.0 +
                      r2 * (-34.0 / 105.0 + r2 * (496.0 / 2835.0 - r2 * 2764.0 / 31185.0)));
            j11 = g + h * x[0] * x[0];
            j12 = h * x[0] * x[1];
            j22 = g + h * x[1] * x[1];
        } else {
            const double s = sech2(r), n1 = x[0] / r, n2 = x[1] / r;
            j11 = g * n2 * n2 + s * n1 * n1;
            j12 = (s - g) * n1 * n2;
            j22 = g * n1 * n1 + s * n2 * n2;
        }
        row0[0] = muF * j11;
        row0[1] = muF * j12;
        row0[2] = c[C_MU] * e3 * g * x[0];
        row1[0] = muF * j12;
        row1[1] = muF * j22;
        row1[2] = c[C_MU] * e3 * g * x[1];
    } else {
        const double s1 = sech2(x[0]), s2 = sech2(x[1]);
        row0[0] = muF * s1 * rQ;
        row0[1] = -muF * a * b * s2 * rQ / Q;
        row0[2] = c[C_MU] * e3 * a * rQ;
        row1[0] = -muF * a * b * s1 * rP / P;
        row1[1] = muF * s2 * rP;
        row1[2] = c[C_MU] * e3 * b * rP;
    }
    row2[2] = e3;
    row3[2] = cop_y * e3;
    row3[3] = c[C_DY] * sech2(x[3]) * F;
    row4[2] = -cop_x * e3;
    row4[4] = -c[C_DX] * sech2(x[4]) * F;
    row5[2] = c[C_MU_Z] * t6 * e3;
    row5[5] = c[C_MU_Z] * sech2(x[5]) * F;
}

/* phi (k,) and, when gradient is not NULL, the block-diagonal Phi (k, k) of one stacked xi
 * of k / 6 contacts (contact_wrenches and jerk_step). */
static void evaluate_contacts(Py_ssize_t k, const double *xi, const double *constants,
                              int radial, double *wrench, double *gradient) {
    if (gradient != NULL) {
        memset(gradient, 0, sizeof(double) * k * k);
    }
    for (Py_ssize_t j = 0; j < k / 6; j++) {
        contact_terms(xi + 6 * j, constants + C_COUNT * j, radial, wrench + 6 * j,
                      gradient != NULL ? gradient + 6 * j * k + 6 * j : NULL, k);
    }
}

/* contact_wrenches(xi, constants, radial, gradient) -> (wrench, gradient or None)
 *
 * f = phi(xi) and, when gradient is true, Phi(xi) of wbc.parametrization for one stacked xi
 * of nc contacts. Shapes: xi (6 nc,); constants (nc, 11) in the column order above; returns
 * new arrays wrench (6 nc,) and gradient (6 nc, 6 nc) (block diagonal).
 */
static PyObject *contact_wrenches(PyObject *Py_UNUSED(module), PyObject *const *args,
                                  Py_ssize_t nargs) {
    PyObject *xi_obj, *constants_obj;
    int radial, with_gradient;
    if (!unpack_args("contact_wrenches", args, nargs, "OOpp", &xi_obj, &constants_obj, &radial,
                     &with_gradient)) {
        return NULL;
    }
    Buffer b[2];
    memset(b, 0, sizeof(b));
    Outputs out = {.count = 0};
    PyObject *result = NULL;
    if (get_buffer(xi_obj, &b[0], "xi", 'd', -1, 0) != 0) goto done;
    const Py_ssize_t k = b[0].size, nc = k / 6;
    if (k == 0 || k % 6 != 0) {
        PyErr_SetString(PyExc_ValueError, "xi must have shape (6 nc,), nc >= 1");
        goto done;
    }
    if (get_buffer(constants_obj, &b[1], "constants", 'd', nc * C_COUNT, 0) != 0) goto done;
    const double *xi = DATA(b[0]), *constants = DATA(b[1]);
    double *wrench = new_output(&out, k, -1);
    double *gradient = with_gradient ? new_output(&out, k, k) : NULL;
    if (wrench == NULL || (with_gradient && gradient == NULL)) goto done;
    evaluate_contacts(k, xi, constants, radial, wrench, gradient);
    result = with_gradient ? pack_outputs(&out, -1) : value_or_none_pair(&out);
done:
    release_outputs(&out);
    release(b, 2);
    return result;
}

/* all_finite(array) -> bool: whether every entry of the float64 array (any layout, or
 * convertible) is finite, without numpy's isfinite and reduction (~1 us less per call). */
static PyObject *all_finite_kernel(PyObject *Py_UNUSED(module), PyObject *const *args,
                                   Py_ssize_t nargs) {
    PyObject *obj;
    if (!unpack_args("all_finite", args, nargs, "O", &obj)) {
        return NULL;
    }
    Buffer b[1];
    memset(b, 0, sizeof(b));
    if (get_buffer(obj, &b[0], "array", 'd', -1, 0) != 0) {
        release(b, 1);
        return NULL;
    }
    const int finite = all_finite(DATA(b[0]), b[0].size);
    release(b, 1);
    return PyBool_FromLong(finite);
}

/* ||T||_1 ||T^-1||_1 of the upper triangular (size, size) row-major T (inf when singular):
 * the exact 1-norm condition number, at most size times the 2-norm one. inv is scratch. */
static double triangular_condition(const double *T, Py_ssize_t size, double *inv) {
    memset(inv, 0, sizeof(double) * size * size);
    for (Py_ssize_t j = size - 1; j >= 0; j--) {
        if (!(T[j * size + j] != 0.0)) {
            return INFINITY;
        }
        inv[j * size + j] = 1.0 / T[j * size + j];
        for (Py_ssize_t i = j - 1; i >= 0; i--) {
            double value = 0.0;
            for (Py_ssize_t p = i + 1; p <= j; p++) {
                value -= T[i * size + p] * inv[p * size + j];
            }
            inv[i * size + j] = value / T[i * size + i];
        }
    }
    double norm = 0.0, inv_norm = 0.0;
    for (Py_ssize_t j = 0; j < size; j++) {
        double column = 0.0, inv_column = 0.0;
        for (Py_ssize_t i = 0; i <= j; i++) {
            column += fabs(T[i * size + j]);
            inv_column += fabs(inv[i * size + j]);
        }
        norm = column > norm ? column : norm;
        inv_norm = inv_column > inv_norm ? inv_column : inv_norm;
    }
    return norm * inv_norm;
}

/* Largest 1-norm condition number of Theta Phi Z for which the kernel solves the null-space
 * least-squares problem itself: far below the ~1e14 at which LAPACK's gelsy (the reference
 * path's rank-revealing solve) would drop a column, so both give the same, unique solution. */
#define JERK_MAX_CONDITION 1e10

/* The arguments of the jerk law, the first ones of jerk_rate and of jerk_step, in order. */
enum { JL_A, JL_AD, JL_FM, JL_GRAV, JL_H, JL_MASS, JL_VD, JL_LD, JL_AD3, JL_LDD, JL_JD3, JL_INT,
       JL_KP, JL_KD, JL_C1, JL_C2, JL_C3, JL_PHI, JL_ROOT, JL_GAIN, JL_OFF, JL_WR, JL_KTAU,
       JL_COUNT };

/* The inputs of one step of the jerk law (see jerk_rate), read by read_jerk_law. */
typedef struct {
    Py_ssize_t k, n;
    double mass, root_damping, k_tau;
    Buffer b[JL_COUNT]; /* the arrays; release with release(law.b, JL_COUNT) */
} JerkLaw;

#define LAW(law, index) DATA((law)->b[index])

/* Reads args[0 : JL_COUNT] into law (zeroed first); 0, or -1 with an exception set. */
static int read_jerk_law(PyObject *const *args, JerkLaw *law) {
    static const char *names[JL_COUNT] = {
        "momentum_map", "momentum_map_dot", "measured", "gravity", "momentum", "mass",
        "com_velocity", "angular_momentum", "com_acceleration", "angular_momentum_rate",
        "com_jerk", "integral", "kp", "kd", "c1", "c2", "c3", "gradient", "root_damping", "gain",
        "offset", "wrench", "k_tau"};
    memset(law, 0, sizeof(*law));
    double *scalars[3] = {&law->mass, &law->root_damping, &law->k_tau};
    const int scalar_index[3] = {JL_MASS, JL_ROOT, JL_KTAU};
    for (int s = 0; s < 3; s++) {
        *scalars[s] = PyFloat_AsDouble(args[scalar_index[s]]);
        if (*scalars[s] == -1.0 && PyErr_Occurred()) {
            return -1;
        }
    }
    if (!(law->root_damping >= 0.0) || !(law->k_tau >= 0.0)) {
        PyErr_SetString(PyExc_ValueError, "root_damping and k_tau must be >= 0");
        return -1;
    }
    Buffer *b = law->b;
    if (get_buffer(args[JL_FM], &b[JL_FM], names[JL_FM], 'd', -1, 0) != 0) return -1;
    const Py_ssize_t k = law->k = b[JL_FM].size;
    if (k == 0 || k % 6 != 0) {
        PyErr_SetString(PyExc_ValueError, "measured must have shape (6 nc,), nc >= 1");
        return -1;
    }
    if (get_buffer(args[JL_OFF], &b[JL_OFF], names[JL_OFF], 'd', -1, 0) != 0) return -1;
    const Py_ssize_t n = law->n = b[JL_OFF].size;
    for (int i = 0; i < JL_COUNT; i++) {
        if (i == JL_FM || i == JL_OFF || i == JL_MASS || i == JL_ROOT || i == JL_KTAU) continue;
        Py_ssize_t size = 6;
        if (i >= JL_VD && i <= JL_JD3) size = 3;
        if (i == JL_A || i == JL_AD) size = 6 * k;
        if (i == JL_PHI) size = k * k;
        if (i == JL_GAIN) size = n * k;
        if (i == JL_WR) size = k;
        if (get_buffer(args[i], &b[i], names[i], 'd', size, 0) != 0) return -1;
    }
    return 0;
}

/* The law of jerk_rate into error, error_rate, zeta (6,) and xi_dot (k,): JERK_OK,
 * JERK_DECLINED, or -1 (no memory, exception set). */
static int jerk_law(const JerkLaw *law, double *error, double *error_rate, double *zeta,
                    double *xi_dot) {
    const Py_ssize_t k = law->k, n = law->n, nz = k - 6;
    const double mass = law->mass, root_damping = law->root_damping, k_tau = law->k_tau;
    const double *A = LAW(law, JL_A), *Ad = LAW(law, JL_AD), *fm = LAW(law, JL_FM);
    const double *gravity = LAW(law, JL_GRAV), *H = LAW(law, JL_H);
    const double *integral = LAW(law, JL_INT), *kp = LAW(law, JL_KP), *kd = LAW(law, JL_KD);
    const double *c1 = LAW(law, JL_C1), *c2 = LAW(law, JL_C2), *c3 = LAW(law, JL_C3);
    const double *Phi = LAW(law, JL_PHI);
    const double *gain = LAW(law, JL_GAIN), *offset = LAW(law, JL_OFF);
    const double *wrench = LAW(law, JL_WR);
    double momentum_d[6], rate_d[6], jerk_d[6];
    for (int i = 0; i < 3; i++) {
        momentum_d[i] = mass * LAW(law, JL_VD)[i];
        momentum_d[3 + i] = LAW(law, JL_LD)[i];
        rate_d[i] = mass * LAW(law, JL_AD3)[i];
        rate_d[3 + i] = LAW(law, JL_LDD)[i];
        jerk_d[i] = mass * LAW(law, JL_JD3)[i];
        jerk_d[3 + i] = 0.0;
    }
    for (int i = 0; i < 6; i++) {
        error[i] = H[i] - momentum_d[i];
    }
    /* scratch: V (6, k) = A Phi then its reflectors, Q (k, k), PZ (k, nz) = Phi Z and
     * pxd (k,) = Phi xi_dot, U (nz, n) = (Theta Phi Z)^T then its reflectors, y (max(n, 12)),
     * inv (nz, nz). */
    const Py_ssize_t ylen = n > 12 ? n : 12;
    double *scratch = malloc(sizeof(double) *
                             (6 * k + k * k + k * nz + k + nz * n + ylen + nz * nz));
    if (scratch == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    double *V = scratch, *Q = V + 6 * k, *PZ = Q + k * k, *pxd = PZ + k * nz;
    double *U = pxd + k, *y = U + nz * n, *inv = y + ylen;
    int status = JERK_OK;

    double rhs[6];
    for (Py_ssize_t i = 0; i < 6; i++) {
        double force = 0.0, force_rate = 0.0;
        for (Py_ssize_t a = 0; a < k; a++) {
            force += A[i * k + a] * fm[a];
            force_rate += Ad[i * k + a] * fm[a];
        }
        error_rate[i] = force - gravity[i] - rate_d[i];
        zeta[i] = error_rate[i] + kd[i] * error[i] + kp[i] * integral[i];
        rhs[i] = jerk_d[i] - c1[i] * error_rate[i] - c2[i] * error[i] - c3[i] * integral[i] -
                 force_rate;
    }
    /* V = A Phi (row i of A Phi is column i of (A Phi)^T); Phi is block diagonal, so row a
     * of Phi is non-zero only in its contact's block of 6 columns: each block of 6 entries
     * of a row of V combines the 6 rows of its block. */
    memset(V, 0, sizeof(double) * 6 * k);
    for (Py_ssize_t i = 0; i < 6; i++) {
        for (Py_ssize_t block = 0; block < k; block += 6) {
            combine_rows(6, 1.0, A + i * k + block, 1, Phi + block * k + block, k, 6,
                         V + i * k + block);
        }
    }
    /* S = R^T (or A Phi with one contact); W (6, 6 or 12) = the columns of [S; sqrt(lambda) 1]. */
    double R[36] = {0.0}, tau[6], W[72], tau_w[6], R_w[36] = {0.0};
    const Py_ssize_t rows = root_damping > 0.0 ? 12 : 6;
    if (nz > 0) {
        column_qr(V, 6, k, tau, R);
        form_q(V, tau, 6, k, Q);
    }
    for (Py_ssize_t j = 0; j < 6; j++) {
        double *w = W + j * rows;
        for (Py_ssize_t i = 0; i < 6; i++) {
            w[i] = nz > 0 ? R[j * 6 + i] : V[i * k + j]; /* S[i][j], S = R^T or A Phi */
        }
        if (rows == 12) {
            memset(w + 6, 0, sizeof(double) * 6);
            w[6 + j] = root_damping;
        }
    }
    column_qr(W, 6, rows, tau_w, R_w);
    memset(y, 0, sizeof(double) * rows);
    memcpy(y, rhs, sizeof(double) * 6);
    apply_qt(W, tau_w, 6, rows, y);
    for (Py_ssize_t j = 0; j < 6; j++) {
        if (R_w[j * 6 + j] == 0.0) {
            status = JERK_DECLINED;
            goto finish;
        }
    }
    back_substitution(R_w, 6, 6, y, 1);
    if (nz == 0) {
        memcpy(xi_dot, y, sizeof(double) * 6);
    } else {
        for (Py_ssize_t i = 0; i < k; i++) {
            xi_dot[i] = dot_from(0.0, Q + i * k, y, 6);
        }
        if (n < nz) {
            status = JERK_DECLINED;
            goto finish;
        }
        double R_t[144], tpz[12];
        if (nz > 12) {
            status = JERK_DECLINED; /* more than three contacts */
            goto finish;
        }
        /* Theta Phi is never formed: with the block-diagonal Phi, PZ = Phi Z (Z: the last nz
         * columns of Q) and pxd = Phi xi_dot cost 6 x 6 blocks, then per joint
         * y = Theta (Phi xi_dot) + k_tau tau* and row i of Theta Phi Z = Theta_i PZ (in U
         * transposed). */
        memset(PZ, 0, sizeof(double) * k * nz);
        for (Py_ssize_t a = 0; a < k; a++) {
            const Py_ssize_t block = a - a % 6;
            combine_rows(6, 1.0, Phi + a * k + block, 1, Q + block * k + 6, k, nz, PZ + a * nz);
            pxd[a] = dot_from(0.0, Phi + a * k + block, xi_dot + block, 6);
        }
        for (Py_ssize_t i = 0; i < n; i++) {
            const double *gain_i = gain + i * k;
            y[i] = dot_from(k_tau * dot_from(offset[i], gain_i, wrench, k), gain_i, pxd, k);
            memset(tpz, 0, sizeof(double) * nz);
            combine_rows(k, 1.0, gain_i, 1, PZ, nz, nz, tpz);
            for (Py_ssize_t c = 0; c < nz; c++) {
                U[c * n + i] = tpz[c];
            }
        }
        double tau_u[12];
        memset(R_t, 0, sizeof(double) * nz * nz);
        column_qr(U, nz, n, tau_u, R_t);
        if (!(triangular_condition(R_t, nz, inv) < JERK_MAX_CONDITION)) {
            status = JERK_DECLINED;
            goto finish;
        }
        apply_qt(U, tau_u, nz, n, y);
        back_substitution(R_t, nz, nz, y, 1);
        for (Py_ssize_t i = 0; i < k; i++) {
            xi_dot[i] -= dot_from(0.0, Q + i * k + 6, y, nz);
        }
    }
    if (!all_finite(xi_dot, k)) {
        status = JERK_DECLINED;
    }
finish:
    free(scratch);
    return status;
}

/* jerk_rate(momentum_map, momentum_map_dot, measured, gravity, momentum, mass, com_velocity,
 *           angular_momentum, com_acceleration, angular_momentum_rate, com_jerk, integral, kp,
 *           kd, c1, c2, c3, gradient, root_damping, gain, offset, wrench, k_tau)
 *     -> (status, error, error_rate, zeta, xi_dot)
 *
 * The linear algebra of one step of wbc.backends.jerk (whose module docstring gives the law):
 *   H_d = (m x_dot_d, L_d), H_dot_d = (m x_ddot_d, L_dot_d), H_ddot_d = (m x_dddot_d, 0)
 *   (wbc.tasks.References.momentum),  H~ = H - H_d,  tau* = Theta f* + theta,
 *   H~_dot = A f_m - m g e3 - H_dot_d,  zeta = H~_dot + K_d H~ + K_p I,
 *   r = H_ddot_d - c1 H~_dot - c2 H~ - c3 I - A_dot f_m,
 *   xi_dot = (A Phi)^+ r                                      (damped: see below)
 *   and with more than one contact
 *   xi_dot -= Z lstsq(Theta Phi Z, Theta Phi xi_dot + K_tau tau*),
 * where (A Phi)^T = [Q_1 Z] [R; 0] (Householder) and (A Phi)^+ r = Q_1 z, z the
 * least-squares solution of [R^T; sqrt(lambda) 1] z = [r; 0] (Householder QR of the stacked
 * matrix, as LAPACK's dgels); with one contact R^T is A Phi itself.
 *
 * Shapes (k = 6 nc, n joints): momentum_map, momentum_map_dot (6, k); measured, wrench (k,):
 * f_m and the current f* = phi(xi); gravity, momentum, integral, kp, kd, c1, c2, c3 (6,); the
 * five references (3,); gradient (k, k), block diagonal (only its 6 x 6 diagonal blocks are
 * read); gain (n, k), offset (n,): the eq. 23 map; outputs (new arrays) error, error_rate,
 * zeta (6,), xi_dot (k,).
 *
 * Returns 0, or 1 (declined; xi_dot undefined) when the caller's reference path must decide:
 * root_damping = 0 and A Phi singular, n < k - 6, more than three contacts (k - 6 > 12, the
 * size of the kernel's R buffer), Theta Phi Z's condition number above JERK_MAX_CONDITION
 * (possibly rank deficient: the reference path's rank-revealing solve gives the
 * minimum-norm solution), or a non-finite xi_dot.
 */
static PyObject *jerk_rate(PyObject *Py_UNUSED(module), PyObject *const *args,
                           Py_ssize_t nargs) {
    if (nargs != JL_COUNT) {
        PyErr_Format(PyExc_TypeError, "jerk_rate() takes %d arguments (%zd given)", JL_COUNT,
                     nargs);
        return NULL;
    }
    JerkLaw law;
    Outputs out = {.count = 0};
    PyObject *result = NULL;
    if (read_jerk_law(args, &law) != 0) goto done;
    double *error = new_output(&out, 6, -1), *error_rate = new_output(&out, 6, -1);
    double *zeta = new_output(&out, 6, -1), *xi_dot = new_output(&out, law.k, -1);
    if (error == NULL || error_rate == NULL || zeta == NULL || xi_dot == NULL) goto done;
    const int status = jerk_law(&law, error, error_rate, zeta, xi_dot);
    if (status >= 0) {
        result = pack_outputs(&out, status);
    }
done:
    release_outputs(&out);
    release(law.b, JL_COUNT);
    return result;
}

/* xi_dot (k,) clipped in place to [-bound, bound] (saturated marks the clipped components),
 * xi_next = xi + dt xi_dot, integral_next = integral + dt error (6,); returns the number of
 * clipped components (jerk_integrate and jerk_step). */
static long integrate_xi(Py_ssize_t k, const double *xi, double *xi_dot, double bound, double dt,
                         const double *integral, const double *error, double *xi_next,
                         double *integral_next, npy_bool *saturated) {
    long clipped = 0;
    for (Py_ssize_t i = 0; i < k; i++) {
        saturated[i] = fabs(xi_dot[i]) > bound;
        if (saturated[i]) {
            xi_dot[i] = copysign(bound, xi_dot[i]);
            clipped++;
        }
        xi_next[i] = xi[i] + dt * xi_dot[i];
    }
    for (int i = 0; i < 6; i++) {
        integral_next[i] = integral[i] + dt * error[i];
    }
    return clipped;
}

/* min and max as Python's builtins compute them on floats (the first argument unless the
 * second is strictly smaller / larger), which wbc.parametrization's float path uses. */
static inline double py_min(double a, double b) {
    return b < a ? b : a;
}

static inline double py_max(double a, double b) {
    return b > a ? b : a;
}

static inline double py_clamp(double x, double lim) {
    return py_min(py_max(x, -lim), lim);
}

/* The bound of the normalised tangential force before phi^-1 (wbc.parametrization._HUGE). */
#define INVERSE_HUGE 1e100

/* xi = phi^-1(f) of one contact (wbc.parametrization._inverse_terms, whose formulas and
 * operation order this follows): f (6,), c the contact's constants, lim = 1 - margin. */
static void inverse_terms(const double *w, const double *c, int radial, double lim,
                          double fz_floor, double *xi) {
    const double F = py_max(w[2], c[C_FZ_MIN] + fz_floor);
    const double muF = c[C_MU] * F;
    double u = py_clamp(w[0] / muF, INVERSE_HUGE), v = py_clamp(w[1] / muF, INVERSE_HUGE);
    if (radial) {
        const double rho = hypot(u, v);
        const double q = atanh(py_min(rho, lim)) / py_max(rho, TINY);
        xi[0] = q * u;
        xi[1] = q * v;
    } else {
        double u2 = u * u, v2 = v * v, uv2 = u2 * v2;
        if (py_max(u2, v2) + 2.0 * uv2 > 1.0) { /* (u, v) outside R: onto its boundary */
            const double sc = 1.0 / py_max(hypot(u, v), 1.0);
            u2 = u2 * sc * sc;
            v2 = v2 * sc * sc;
            const double uv8 = 8.0 * u2 * v2;
            const double k1 = 2.0 / py_max(u2 + sqrt(u2 * u2 + uv8), TINY);
            const double k2 = 2.0 / py_max(v2 + sqrt(v2 * v2 + uv8), TINY);
            const double scale = sc * sqrt(py_min(1.0, py_min(k1, k2)));
            u = u * scale;
            v = v * scale;
            u2 = u * u;
            v2 = v * v;
            uv2 = u2 * v2;
        }
        const double den = 1.0 - uv2;
        xi[0] = atanh(py_clamp(u * sqrt((1.0 + v2) / den), lim));
        xi[1] = atanh(py_clamp(v * sqrt((1.0 + u2) / den), lim));
    }
    xi[2] = log(F - c[C_FZ_MIN]);
    xi[3] = atanh(py_clamp((w[3] / F - c[C_DY0]) / c[C_DY], lim));
    xi[4] = atanh(py_clamp((-w[4] / F - c[C_DX0]) / c[C_DX], lim));
    xi[5] = atanh(py_clamp(w[5] / (c[C_MU_Z] * F), lim));
}

/* x (k,) = A^+ b, the minimum-norm solution of A x = b for A (6, k) of full row rank
 * (wbc.linalg.minimum_norm_split): x = Q [y; 0] with row_space_solve's Q and y. V (6, k) is
 * scratch. Returns 0, or 1 when A is rank deficient or not finite. */
static int minimum_norm_solve(const double *A, Py_ssize_t k, const double *b, double *x,
                              double *V) {
    double tau[6], R[36], y[6];
    if (row_space_solve(A, k, b, V, tau, R, y) != 0) {
        return 1;
    }
    memset(x, 0, sizeof(double) * k);
    memcpy(x, y, sizeof(double) * 6);
    for (Py_ssize_t j = 5; j >= 0; j--) { /* Q [y; 0] = H_0 ... H_5 [y; 0] */
        const double *v = V + j * k;
        const double dot = tau[j] * dot_from(0.0, v + j, x + j, k - j);
        for (Py_ssize_t i = j; i < k; i++) {
            x[i] -= dot * v[i];
        }
    }
    return 0;
}

/* jerk_step(<the 23 arguments of jerk_rate>, xi, xi_dot_bound, dt, constants, radial, k_e,
 *           margin, fz_floor)
 *     -> None, or (clipped, error, error_rate, zeta, xi_dot, saturated, xi_next,
 *                  integral_next, wrench_next, gradient_next, wrench_out, xi_d)
 *
 * A whole step of the jerk law (wbc.backends.jerk) in one call: jerk_rate at xi (whose phi and
 * Phi the caller passes as wrench and gradient); with k_e > 0 the regularisation of eq. 24,
 *   xi_d = phi^-1(A^+ (H_dot_d + m g e3)),  xi_dot -= k_e (xi - xi_d)
 * (minimum_norm_solve, then inverse_terms with lim = 1 - margin and fz_floor, per contact);
 * then jerk_integrate (xi_dot clipped to +-xi_dot_bound, explicit Euler for xi and the
 * integral by dt) and contact_wrenches at xi_next (constants (nc, 11), radial: the tangential
 * map). Returns None when jerk_rate declines or, with k_e > 0, when A is rank deficient or
 * A^+ (H_dot_d + m g e3) is not finite (nothing is integrated: the caller's path in parts
 * decides); else the number of clipped components and new arrays: those of jerk_rate (xi_dot
 * regularised and clipped), saturated (k,) bool, xi_next (k,), integral_next (6,),
 * phi(xi_next) (k,), Phi(xi_next) (k, k), a copy of phi(xi_next) (the backend keeps one and
 * returns the other) and xi_d (k,) (None when k_e = 0).
 */
static PyObject *jerk_step(PyObject *Py_UNUSED(module), PyObject *const *args,
                           Py_ssize_t nargs) {
    enum { XI_ = JL_COUNT, BOUND_, DT_, CONST_, RADIAL_, KE_, MARGIN_, FLOOR_, COUNT };
    if (nargs != COUNT) {
        PyErr_Format(PyExc_TypeError, "jerk_step() takes %d arguments (%zd given)", COUNT,
                     nargs);
        return NULL;
    }
    JerkLaw law;
    Buffer b[2];
    memset(b, 0, sizeof(b));
    Outputs out = {.count = 0};
    PyObject *result = NULL;
    if (read_jerk_law(args, &law) != 0) goto done;
    const Py_ssize_t k = law.k;
    const double bound = PyFloat_AsDouble(args[BOUND_]), dt = PyFloat_AsDouble(args[DT_]);
    const double k_e = PyFloat_AsDouble(args[KE_]), margin = PyFloat_AsDouble(args[MARGIN_]);
    const double fz_floor = PyFloat_AsDouble(args[FLOOR_]);
    const int radial = PyObject_IsTrue(args[RADIAL_]);
    if (PyErr_Occurred() || radial < 0 ||
        get_buffer(args[XI_], &b[0], "xi", 'd', k, 0) != 0 ||
        get_buffer(args[CONST_], &b[1], "constants", 'd', (k / 6) * C_COUNT, 0) != 0) {
        goto done;
    }
    double *error = new_output(&out, 6, -1), *error_rate = new_output(&out, 6, -1);
    double *zeta = new_output(&out, 6, -1), *xi_dot = new_output(&out, k, -1);
    npy_bool *saturated = add_output(&out, k, -1, NPY_BOOL);
    double *xi_next = new_output(&out, k, -1), *integral_next = new_output(&out, 6, -1);
    double *wrench = new_output(&out, k, -1), *gradient = new_output(&out, k, k);
    double *wrench_out = new_output(&out, k, -1);
    double *xi_d = k_e > 0.0 ? new_output(&out, k, -1) : NULL;
    if (error == NULL || error_rate == NULL || zeta == NULL || xi_dot == NULL ||
        saturated == NULL || xi_next == NULL || integral_next == NULL || wrench == NULL ||
        gradient == NULL || wrench_out == NULL || (k_e > 0.0 && xi_d == NULL)) {
        goto done;
    }
    const double *xi = DATA(b[0]), *constants = DATA(b[1]);
    int status = jerk_law(&law, error, error_rate, zeta, xi_dot);
    if (status == JERK_OK && k_e > 0.0) {
        /* b = H_dot_d + m g e3 (wbc.tasks.References.momentum, as jerk_law reads it) */
        double rhs[6], *wrench_d = wrench_out, *V = gradient; /* both free until the end */
        for (int i = 0; i < 3; i++) {
            rhs[i] = law.mass * LAW(&law, JL_AD3)[i] + LAW(&law, JL_GRAV)[i];
            rhs[3 + i] = LAW(&law, JL_LDD)[i] + LAW(&law, JL_GRAV)[3 + i];
        }
        if (minimum_norm_solve(LAW(&law, JL_A), k, rhs, wrench_d, V) != 0 ||
            !all_finite(wrench_d, k)) {
            status = JERK_DECLINED;
        } else {
            for (Py_ssize_t j = 0; j < k / 6; j++) {
                inverse_terms(wrench_d + 6 * j, constants + C_COUNT * j, radial, 1.0 - margin,
                              fz_floor, xi_d + 6 * j);
            }
            for (Py_ssize_t i = 0; i < k; i++) {
                xi_dot[i] -= k_e * (xi[i] - xi_d[i]);
            }
        }
    }
    if (status == JERK_DECLINED) {
        result = Py_NewRef(Py_None);
    } else if (status == JERK_OK) {
        const long clipped = integrate_xi(k, xi, xi_dot, bound, dt, LAW(&law, JL_INT), error,
                                          xi_next, integral_next, saturated);
        evaluate_contacts(k, xi_next, constants, radial, wrench, gradient);
        memcpy(wrench_out, wrench, sizeof(double) * k);
        result = PyTuple_New(12); /* clipped, the 10 arrays, xi_d or None */
        if (result != NULL) {
            PyObject *count = PyLong_FromLong(clipped);
            if (count == NULL) {
                Py_CLEAR(result);
                goto done;
            }
            PyTuple_SET_ITEM(result, 0, count);
            for (int i = 0; i < out.count; i++) {
                PyTuple_SET_ITEM(result, 1 + i, out.arrays[i]);
            }
            if (xi_d == NULL) {
                PyTuple_SET_ITEM(result, 11, Py_NewRef(Py_None));
            }
            out.count = 0;
        }
    }
done:
    release_outputs(&out);
    release(b, 2);
    release(law.b, JL_COUNT);
    return result;
}

/* snapshot_terms(upper, bias, momentum, com, com_velocity, q, v, q_index, v_index, feet,
 *                foot_state)
 *     -> (mass_matrix, bias, momentum, com, com_velocity, q, v, s, s_dot, foot_states)
 *
 * The arrays of wbc.robot.model.RobotState that the snapshot copies out of pin.Data and its
 * arguments, as new arrays in one call: mass_matrix is the symmetric matrix whose upper
 * triangle (diagonal included) is upper's (pinocchio's crba fills M's upper triangle only);
 * bias, momentum, com, com_velocity, q and v are copies; s = q[q_index], s_dot = v[v_index];
 * foot_states the dict {name: foot_state(fields)} of the feet, a tuple of (name, source) pairs
 * (source: the foot's _FrameSource, see foot_terms), in their order; foot_state is the
 * FootState class (a tuple subclass), built as tuple.__new__(foot_state, fields) builds it.
 * Shapes: upper (nv, nv), any strides (pinocchio's data.M is column-major); bias (nv,);
 * momentum (6,); com, com_velocity (3,); q (nq,); v (nv,); q_index, v_index (n,) int64.
 */
static PyObject *snapshot_terms(PyObject *Py_UNUSED(module), PyObject *const *args,
                                Py_ssize_t nargs) {
    enum { H_, MOM_, COM_, COMV_, Q_, V_, QI_, VI_, COUNT };
    static const char *names[COUNT] = {"bias", "momentum", "com",     "com_velocity",
                                       "q",    "v",        "q_index", "v_index"};
    PyObject *upper_obj, *objs[COUNT], *feet, *foot_state;
    if (!unpack_args("snapshot_terms", args, nargs, "OOOOOOOOOOO", &upper_obj, &objs[H_],
                     &objs[MOM_], &objs[COM_], &objs[COMV_], &objs[Q_], &objs[V_], &objs[QI_],
                     &objs[VI_], &feet, &foot_state)) {
        return NULL;
    }
    if (!PyTuple_Check(feet)) {
        PyErr_SetString(PyExc_ValueError, "feet must be a tuple of (name, source) pairs");
        return NULL;
    }
    if (!PyType_Check(foot_state) ||
        !PyType_IsSubtype((PyTypeObject *)foot_state, &PyTuple_Type)) {
        PyErr_SetString(PyExc_ValueError, "foot_state must be a tuple subclass");
        return NULL;
    }
    Strided upper;
    if (get_strided(upper_obj, &upper) != 0) {
        PyErr_SetString(PyExc_ValueError, "upper must be a square float64 array");
        return NULL;
    }
    Buffer b[COUNT];
    memset(b, 0, sizeof(b));
    Outputs out = {.count = 0};
    PyObject *result = NULL, *foot_states = NULL;
    const Py_ssize_t nv = upper.rows;
    if (upper.ndim != 2 || upper.rows != upper.cols) {
        PyErr_SetString(PyExc_ValueError, "upper must be a square float64 array");
        goto done;
    }
    const Py_ssize_t sizes[COUNT] = {nv, 6, 3, 3, -1, nv, -1, -1};
    for (int i = 0; i < COUNT; i++) {
        if (get_buffer(objs[i], &b[i], names[i], i >= QI_ ? 'q' : 'd', sizes[i], 0) != 0) {
            goto done;
        }
    }
    const Py_ssize_t nq = b[Q_].size, n = b[QI_].size;
    if (b[VI_].size != n) {
        PyErr_SetString(PyExc_ValueError, "q_index and v_index must have one length");
        goto done;
    }
    const long long *q_index = (const long long *)b[QI_].data;
    const long long *v_index = (const long long *)b[VI_].data;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (q_index[i] < 0 || q_index[i] >= nq || v_index[i] < 0 || v_index[i] >= nv) {
            PyErr_SetString(PyExc_ValueError, "q_index or v_index has an index out of range");
            goto done;
        }
    }
    double *full = new_output(&out, nv, nv);
    if (full == NULL) goto done;
    for (Py_ssize_t i = 0; i < nv; i++) {
        for (Py_ssize_t j = i; j < nv; j++) {
            full[i * nv + j] = full[j * nv + i] = AT(upper, i, j);
        }
    }
    for (int i = H_; i <= V_; i++) {
        double *copy = new_output(&out, b[i].size, -1);
        if (copy == NULL) goto done;
        memcpy(copy, b[i].data, sizeof(double) * b[i].size);
    }
    double *s = new_output(&out, n, -1), *s_dot = new_output(&out, n, -1);
    if (s == NULL || s_dot == NULL) goto done;
    for (Py_ssize_t i = 0; i < n; i++) {
        s[i] = DATA(b[Q_])[q_index[i]];
        s_dot[i] = DATA(b[V_])[v_index[i]];
    }
    foot_states = PyDict_New();
    if (foot_states == NULL) goto done;
    for (Py_ssize_t f = 0; f < PyTuple_GET_SIZE(feet); f++) {
        PyObject *pair = PyTuple_GET_ITEM(feet, f);
        if (!PyTuple_Check(pair) || PyTuple_GET_SIZE(pair) != 2) {
            PyErr_SetString(PyExc_ValueError, "feet must be a tuple of (name, source) pairs");
            goto done;
        }
        Outputs fields = {.count = 0};
        if (foot_terms(PyTuple_GET_ITEM(pair, 1), DATA(b[COM_]), DATA(b[COMV_]), &fields) != 0) {
            release_outputs(&fields);
            goto done;
        }
        PyObject *packed = pack_outputs(&fields, -1);
        release_outputs(&fields);
        PyObject *arguments = packed == NULL ? NULL : PyTuple_Pack(1, packed);
        Py_XDECREF(packed);
        PyObject *state = arguments == NULL
                              ? NULL
                              : PyTuple_Type.tp_new((PyTypeObject *)foot_state, arguments, NULL);
        Py_XDECREF(arguments);
        const int failed = state == NULL || PyDict_SetItem(foot_states, PyTuple_GET_ITEM(pair, 0),
                                                           state) != 0;
        Py_XDECREF(state);
        if (failed) goto done;
    }
    result = PyTuple_New(out.count + 1);
    if (result == NULL) goto done;
    for (int i = 0; i < out.count; i++) {
        PyTuple_SET_ITEM(result, i, out.arrays[i]);
    }
    PyTuple_SET_ITEM(result, out.count, foot_states);
    out.count = 0;
    foot_states = NULL;
done:
    Py_XDECREF(foot_states);
    release_outputs(&out);
    release(b, COUNT);
    strided_release(&upper);
    return result;
}

/* Copies the float64 array item, of shape (rows, cols) (or (cols,) when rows == 1), any
 * strides, into the block of the row-major out (row stride width) whose top-left entry is
 * (row0, col0). */
static int copy_block(PyObject *item, const char *name, Py_ssize_t rows, Py_ssize_t cols,
                      double *out, Py_ssize_t width, Py_ssize_t row0, Py_ssize_t col0) {
    Strided m;
    const int found = get_strided(item, &m) == 0;
    if (!found || m.rows != rows || m.cols != cols || (m.ndim == 1 && rows != 1)) {
        if (found) {
            strided_release(&m);
        }
        if (rows == 1) {
            PyErr_Format(PyExc_ValueError, "%s must be a float64 array of shape (%zd,)", name,
                         cols);
        } else {
            PyErr_Format(PyExc_ValueError, "%s must be a float64 array of shape (%zd, %zd)",
                         name, rows, cols);
        }
        return -1;
    }
    for (Py_ssize_t i = 0; i < rows; i++) {
        double *target = out + (row0 + i) * width + col0;
        if (m.col_stride == sizeof(double)) {
            memcpy(target, &AT(m, i, 0), sizeof(double) * cols);
        } else {
            for (Py_ssize_t j = 0; j < cols; j++) {
                target[j] = AT(m, i, j);
            }
        }
    }
    strided_release(&m);
    return 0;
}

/* The names of the active feet (a tuple of str), checked once per call of the kernels below. */
static int check_feet(PyObject *feet) {
    if (!PyTuple_Check(feet)) {
        PyErr_SetString(PyExc_ValueError, "feet must be a tuple of foot names");
        return -1;
    }
    for (Py_ssize_t k = 0; k < PyTuple_GET_SIZE(feet); k++) {
        if (!PyUnicode_Check(PyTuple_GET_ITEM(feet, k))) {
            PyErr_SetString(PyExc_ValueError, "feet must be a tuple of foot names");
            return -1;
        }
    }
    return 0;
}

/* stack_contacts(foot_states, feet, jacobian_field, jdot_v_field, map_field, map_dot_field, nv)
 *     -> (jacobian, jdot_v, momentum_map, momentum_map_dot)
 *
 * The stacking of wbc.torques.contact_set: foot_states maps a foot's name to its FootState
 * (RobotState.feet), feet is the tuple of the active feet's names in stacking order, the
 * fields the positions in a FootState of (jacobian, jdot_v, wrench_to_momentum,
 * wrench_to_momentum_dot); per foot (arrays of any strides) its (6, nv) Jacobian and (6,)
 * J_dot v go one below the other, its (6, 6) A_k and A_k_dot side by side. Returns new arrays
 * (6 nc, nv), (6 nc,), (6, 6 nc), (6, 6 nc); a foot missing from foot_states raises its
 * KeyError.
 */
static PyObject *stack_contacts(PyObject *Py_UNUSED(module), PyObject *const *args,
                                Py_ssize_t nargs) {
    PyObject *foot_states, *feet;
    Py_ssize_t fields[4], nv;
    if (!unpack_args("stack_contacts", args, nargs, "OOnnnnn", &foot_states, &feet, &fields[0],
                     &fields[1], &fields[2], &fields[3], &nv)) {
        return NULL;
    }
    static const char *names[4] = {"jacobian", "jdot_v", "wrench_to_momentum",
                                   "wrench_to_momentum_dot"};
    if (check_feet(feet) != 0) {
        return NULL;
    }
    if (nv < 0) {
        PyErr_SetString(PyExc_ValueError, "nv must be >= 0");
        return NULL;
    }
    const Py_ssize_t nc = PyTuple_GET_SIZE(feet);
    Outputs out = {.count = 0};
    PyObject *result = NULL;
    PyObject *states = PyTuple_New(nc); /* holds the FootStates while they are read */
    if (states == NULL) {
        return NULL;
    }
    for (Py_ssize_t k = 0; k < nc; k++) {
        PyObject *foot = PyObject_GetItem(foot_states, PyTuple_GET_ITEM(feet, k));
        if (foot == NULL) goto done;
        PyTuple_SET_ITEM(states, k, foot);
        for (int i = 0; i < 4; i++) {
            if (!PyTuple_Check(foot) || fields[i] < 0 || fields[i] >= PyTuple_GET_SIZE(foot)) {
                PyErr_SetString(PyExc_ValueError, "foot_states must map names to FootState");
                goto done;
            }
        }
    }
    double *jacobian = new_output(&out, 6 * nc, nv), *jdot_v = new_output(&out, 6 * nc, -1);
    double *map = new_output(&out, 6, 6 * nc), *map_dot = new_output(&out, 6, 6 * nc);
    if (jacobian == NULL || jdot_v == NULL || map == NULL || map_dot == NULL) {
        goto done;
    }
    for (Py_ssize_t k = 0; k < nc; k++) {
        PyObject *foot = PyTuple_GET_ITEM(states, k);
        if (copy_block(PyTuple_GET_ITEM(foot, fields[0]), names[0], 6, nv, jacobian, nv, 6 * k,
                       0) ||
            copy_block(PyTuple_GET_ITEM(foot, fields[1]), names[1], 1, 6, jdot_v, 6 * nc, 0,
                       6 * k) ||
            copy_block(PyTuple_GET_ITEM(foot, fields[2]), names[2], 6, 6, map, 6 * nc, 0,
                       6 * k) ||
            copy_block(PyTuple_GET_ITEM(foot, fields[3]), names[3], 6, 6, map_dot, 6 * nc, 0,
                       6 * k)) {
            goto done;
        }
    }
    result = pack_outputs(&out, -1);
done:
    Py_DECREF(states);
    release_outputs(&out);
    return result;
}

/* stack_wrenches(measured, feet) -> (6 nc,)
 *
 * np.concatenate([measured[foot] for foot in feet]) for (6,) wrenches (float64 of any
 * strides, or convertible): measured is a mapping from foot name to wrench, feet the tuple of
 * the active feet in stacking order. A foot missing from measured raises its KeyError (as
 * measured[foot] does); a wrench of another shape a ValueError naming the foot. */
static PyObject *stack_wrenches(PyObject *Py_UNUSED(module), PyObject *const *args,
                                Py_ssize_t nargs) {
    PyObject *measured, *feet;
    if (!unpack_args("stack_wrenches", args, nargs, "OO", &measured, &feet) ||
        check_feet(feet) != 0) {
        return NULL;
    }
    const Py_ssize_t nc = PyTuple_GET_SIZE(feet);
    Outputs out = {.count = 0};
    double *stacked = new_output(&out, 6 * nc, -1);
    if (stacked == NULL) {
        return NULL;
    }
    for (Py_ssize_t k = 0; k < nc; k++) {
        PyObject *foot = PyTuple_GET_ITEM(feet, k);
        PyObject *wrench = PyObject_GetItem(measured, foot);
        if (wrench == NULL) {
            release_outputs(&out);
            return NULL;
        }
        const int failed = copy_block(wrench, "wrench", 1, 6, stacked, 6 * nc, 0, 6 * k);
        Py_DECREF(wrench);
        if (failed) {
            /* the message names the foot (formatted only here, not at every call) */
            PyErr_Clear();
            PyErr_Format(PyExc_ValueError,
                         "the measured wrench of foot %R must be a float64 array of shape (6,)",
                         foot);
            release_outputs(&out);
            return NULL;
        }
    }
    PyObject *result = out.arrays[0];
    out.arrays[0] = NULL;
    out.count = 0;
    return result;
}

/* split_wrenches(wrenches, feet) -> {foot: (6,)}
 *
 * The stacked wrenches (6 nc,) as a dict of new (6,) arrays, one per foot of the tuple feet
 * in its order (wbc.torques.ContactSet.split). */
static PyObject *split_wrenches(PyObject *Py_UNUSED(module), PyObject *const *args,
                                Py_ssize_t nargs) {
    PyObject *stacked_obj, *feet;
    if (!unpack_args("split_wrenches", args, nargs, "OO", &stacked_obj, &feet) ||
        check_feet(feet) != 0) {
        return NULL;
    }
    const Py_ssize_t nc = PyTuple_GET_SIZE(feet);
    Buffer b[1];
    memset(b, 0, sizeof(b));
    if (get_buffer(stacked_obj, &b[0], "wrenches", 'd', 6 * nc, 0) != 0) {
        release(b, 1);
        return NULL;
    }
    PyObject *parts = PyDict_New();
    for (Py_ssize_t k = 0; parts != NULL && k < nc; k++) {
        const npy_intp dims[1] = {6};
        PyObject *part = PyArray_SimpleNew(1, dims, NPY_FLOAT64);
        if (part == NULL) {
            Py_CLEAR(parts);
            break;
        }
        memcpy(PyArray_DATA((PyArrayObject *)part), DATA(b[0]) + 6 * k, 6 * sizeof(double));
        const int failed = PyDict_SetItem(parts, PyTuple_GET_ITEM(feet, k), part);
        Py_DECREF(part);
        if (failed) {
            Py_CLEAR(parts);
        }
    }
    release(b, 1);
    return parts;
}

/* The largest violation of K by the stacked wrenches f (6 nc,): the max over the contacts of
 * max(0, -m) for the margins m of wbc.contacts.RectangularContact.worst_margin,
 *   fz - fz_min, mu fz - hypot(fx, fy), -my - x_min fz, x_max fz + my, mx - y_min fz,
 *   y_max fz - mx, mu_z fz - mz, mu_z fz + mz,
 * with the constants (nc, 7) of wbc.contacts.stack_margin_constants. f must be finite. */
static double cone_violation(const double *f, const double *constants, Py_ssize_t nc) {
    double violation = 0.0;
    for (Py_ssize_t j = 0; j < nc; j++) {
        const double *w = f + 6 * j, *c = constants + 7 * j;
        const double fz = w[2], mx = w[3], my = w[4], mz = w[5];
        const double margins[8] = {
            fz - c[0],      c[1] * fz - hypot(w[0], w[1]), -my - c[2] * fz, c[3] * fz + my,
            mx - c[4] * fz, c[5] * fz - mx,                c[6] * fz - mz,  c[6] * fz + mz,
        };
        for (int i = 0; i < 8; i++) {
            violation = -margins[i] > violation ? -margins[i] : violation;
        }
    }
    return violation;
}

/* Reads the stacked wrenches (6 nc,) and their margin constants (nc, 7) into b[0], b[1]. */
static int get_wrenches_and_constants(PyObject *wrenches, PyObject *constants, Buffer b[2]) {
    if (get_buffer(wrenches, &b[0], "wrenches", 'd', -1, 0) != 0) {
        return -1;
    }
    const Py_ssize_t k = b[0].size;
    if (k == 0 || k % 6 != 0) {
        PyErr_SetString(PyExc_ValueError, "wrenches must have shape (6 nc,), nc >= 1");
        return -1;
    }
    return get_buffer(constants, &b[1], "constants", 'd', k / 6 * 7, 0);
}

/* k_violation(wrenches, constants) -> float
 *
 * The largest violation of K by the stacked wrenches (cone_violation above; the SOCP
 * backend's check of its exact K). Shapes: wrenches (6 nc,), constants (nc, 7). NaN when a
 * wrench is not finite.
 */
static PyObject *k_violation(PyObject *Py_UNUSED(module), PyObject *const *args,
                             Py_ssize_t nargs) {
    PyObject *wrenches, *constants;
    if (!unpack_args("k_violation", args, nargs, "OO", &wrenches, &constants)) {
        return NULL;
    }
    Buffer b[2];
    memset(b, 0, sizeof(b));
    PyObject *result = NULL;
    if (get_wrenches_and_constants(wrenches, constants, b) == 0) {
        const double *f = DATA(b[0]);
        const Py_ssize_t k = b[0].size;
        result = PyFloat_FromDouble(all_finite(f, k) ? cone_violation(f, DATA(b[1]), k / 6)
                                                     : NAN);
    }
    release(b, 2);
    return result;
}

/* torques_and_violation(gain, offset, wrenches, constants) -> (violation, tau)
 *
 * The tail of wbc.backends.base.Controller.step: tau = gain f + offset (TorqueMap.torques) and
 * the largest violation of K by f (cone_violation). Shapes (n joints, k = 6 nc, nc from
 * constants): gain (n, k), offset (n,), constants (nc, 7) (wbc.contacts.stack_margin_constants);
 * wrenches: a float64 array (or convertible to one), which a backend chose; tau (n,) a new
 * array. Returns (NaN, None) when the wrenches do not have shape (k,) or one is not finite.
 */
static PyObject *torques_and_violation(PyObject *Py_UNUSED(module), PyObject *const *args,
                                       Py_ssize_t nargs) {
    enum { F_, CONST_, GAIN_, OFF_, COUNT };
    PyObject *objs[COUNT];
    if (!unpack_args("torques_and_violation", args, nargs, "OOOO", &objs[GAIN_], &objs[OFF_],
                     &objs[F_], &objs[CONST_])) {
        return NULL;
    }
    Buffer b[COUNT];
    memset(b, 0, sizeof(b));
    Outputs out = {.count = 0};
    PyObject *result = NULL;
    if (get_buffer(objs[CONST_], &b[CONST_], "constants", 'd', -1, 0) != 0 ||
        get_buffer(objs[OFF_], &b[OFF_], "offset", 'd', -1, 0) != 0 ||
        get_buffer(objs[F_], &b[F_], "wrenches", 'd', -1, 0) != 0) {
        goto done;
    }
    const Py_ssize_t nc = b[CONST_].size / 7, k = 6 * nc, n = b[OFF_].size;
    if (nc < 1 || 7 * nc != b[CONST_].size) {
        PyErr_SetString(PyExc_ValueError, "constants must have shape (nc, 7), nc >= 1");
        goto done;
    }
    if (get_buffer(objs[GAIN_], &b[GAIN_], "gain", 'd', n * k, 0) != 0) {
        goto done;
    }
    PyObject *wrenches = b[F_].owned != NULL ? b[F_].owned : objs[F_];
    const int one_dimensional = PyArray_Check(wrenches) &&
                                PyArray_NDIM((PyArrayObject *)wrenches) == 1;
    const double *gain = DATA(b[GAIN_]), *offset = DATA(b[OFF_]), *f = DATA(b[F_]);
    if (!one_dimensional || b[F_].size != k || !all_finite(f, k)) {
        result = value_and_array(NAN, NULL);
        goto done;
    }
    double *tau = new_output(&out, n, -1);
    if (tau == NULL) goto done;
    const double violation = cone_violation(f, DATA(b[CONST_]), nc);
    for (Py_ssize_t i = 0; i < n; i++) {
        tau[i] = dot_from(offset[i], gain + i * k, f, k);
    }
    result = value_and_array(violation, out.arrays[0]);
done:
    release_outputs(&out);
    release(b, COUNT);
    return result;
}

/* affine_wrenches(x, offset, basis) -> (largest, wrenches)
 *
 * f = f_u + Z x of a solver's x (wbc.backends.wrench_problem.WrenchProblem.wrenches), a new
 * array, and ||f||_inf. Shapes: x (nx,), offset (k,), basis (k, nx). Returns (NaN, None) when
 * x is not finite.
 */
static PyObject *affine_wrenches(PyObject *Py_UNUSED(module), PyObject *const *args,
                                 Py_ssize_t nargs) {
    enum { X_, OFF_, BASIS_, COUNT };
    PyObject *objs[COUNT];
    if (!unpack_args("affine_wrenches", args, nargs, "OOO", &objs[X_], &objs[OFF_],
                     &objs[BASIS_])) {
        return NULL;
    }
    Buffer b[COUNT];
    memset(b, 0, sizeof(b));
    Outputs out = {.count = 0};
    PyObject *result = NULL;
    if (get_buffer(objs[X_], &b[X_], "x", 'd', -1, 0) != 0 ||
        get_buffer(objs[OFF_], &b[OFF_], "offset", 'd', -1, 0) != 0) {
        goto done;
    }
    const Py_ssize_t nx = b[X_].size, k = b[OFF_].size;
    if (get_buffer(objs[BASIS_], &b[BASIS_], "basis", 'd', k * nx, 0) != 0) {
        goto done;
    }
    const double *x = DATA(b[X_]), *offset = DATA(b[OFF_]), *basis = DATA(b[BASIS_]);
    if (!all_finite(x, nx)) {
        result = value_and_array(NAN, NULL);
        goto done;
    }
    double *f = new_output(&out, k, -1);
    if (f == NULL) goto done;
    double largest = 0.0;
    for (Py_ssize_t i = 0; i < k; i++) {
        const double value = dot_from(offset[i], basis + i * nx, x, nx);
        f[i] = value;
        largest = fabs(value) > largest ? fabs(value) : largest;
    }
    result = value_and_array(largest, out.arrays[0]);
done:
    release_outputs(&out);
    release(b, COUNT);
    return result;
}

/* linear_violation(matrix, bound, wrenches) -> float
 *
 * max(0, max_r (M f - r)_r), the largest violation of the rows M f <= r
 * (wbc.backends.qp.QPBackend's linearised K). Shapes: matrix (m, k), bound (m,), wrenches
 * (k,). NaN in the data gives NaN.
 */
static PyObject *linear_violation(PyObject *Py_UNUSED(module), PyObject *const *args,
                                  Py_ssize_t nargs) {
    enum { M_, R_, F_, COUNT };
    PyObject *objs[COUNT];
    if (!unpack_args("linear_violation", args, nargs, "OOO", &objs[M_], &objs[R_], &objs[F_])) {
        return NULL;
    }
    Buffer b[COUNT];
    memset(b, 0, sizeof(b));
    PyObject *result = NULL;
    if (get_buffer(objs[R_], &b[R_], "bound", 'd', -1, 0) != 0 ||
        get_buffer(objs[F_], &b[F_], "wrenches", 'd', -1, 0) != 0) {
        goto done;
    }
    const Py_ssize_t m = b[R_].size, k = b[F_].size;
    if (get_buffer(objs[M_], &b[M_], "matrix", 'd', m * k, 0) != 0) {
        goto done;
    }
    const double *matrix = DATA(b[M_]), *bound = DATA(b[R_]), *f = DATA(b[F_]);
    double violation = 0.0;
    int nan_seen = 0;
    for (Py_ssize_t r = 0; r < m; r++) {
        const double value = dot_from(-bound[r], matrix + r * k, f, k);
        nan_seen |= isnan(value);
        violation = value > violation ? value : violation;
    }
    result = PyFloat_FromDouble(nan_seen ? NAN : violation);
done:
    release(b, COUNT);
    return result;
}

/* jerk_integrate(xi, xi_dot, bound, dt, integral, error)
 *     -> (clipped, xi_next, integral_next, saturated)
 *
 * The end of a jerk-law step (wbc.backends.jerk.JerkBackend.choose): xi_dot is clipped in
 * place to [-bound, bound] (saturated[i]: whether component i was), then
 *   xi_next = xi + dt xi_dot,  integral_next = integral + dt error.
 * Shapes: xi, xi_dot (k,); integral, error (6,). Returns the number of clipped components and
 * new arrays xi_next (k,), integral_next (6,), saturated (k,) bool.
 */
static PyObject *jerk_integrate(PyObject *Py_UNUSED(module), PyObject *const *args,
                                Py_ssize_t nargs) {
    enum { XI_, XID_, INT_, ERR_, COUNT };
    static const char *names[COUNT] = {"xi", "xi_dot", "integral", "error"};
    PyObject *objs[COUNT];
    double bound, dt;
    if (!unpack_args("jerk_integrate", args, nargs, "OOddOO", &objs[XI_], &objs[XID_], &bound,
                     &dt, &objs[INT_], &objs[ERR_])) {
        return NULL;
    }
    Buffer b[COUNT];
    memset(b, 0, sizeof(b));
    Outputs out = {.count = 0};
    PyObject *result = NULL;
    if (get_buffer(objs[XI_], &b[XI_], names[XI_], 'd', -1, 0) != 0) goto done;
    const Py_ssize_t k = b[XI_].size;
    const Py_ssize_t sizes[COUNT] = {k, k, 6, 6};
    for (int i = XID_; i < COUNT; i++) {
        if (get_buffer(objs[i], &b[i], names[i], 'd', sizes[i], i == XID_) != 0) goto done;
    }
    const double *xi = DATA(b[XI_]), *integral = DATA(b[INT_]), *error = DATA(b[ERR_]);
    double *xi_dot = DATA(b[XID_]);
    double *xi_next = new_output(&out, k, -1), *integral_next = new_output(&out, 6, -1);
    npy_bool *saturated = add_output(&out, k, -1, NPY_BOOL);
    if (xi_next == NULL || integral_next == NULL || saturated == NULL) goto done;
    result = pack_outputs(&out, integrate_xi(k, xi, xi_dot, bound, dt, integral, error, xi_next,
                                             integral_next, saturated));
done:
    release_outputs(&out);
    release(b, COUNT);
    return result;
}

static PyMethodDef methods[] = {
    {"torque_map", (PyCFunction)(void (*)(void))torque_map, METH_FASTCALL,
     "The eq. 23 torque map (see wbc.torques.torque_map)."},
    {"wrench_problem", (PyCFunction)(void (*)(void))wrench_problem, METH_FASTCALL,
     "The centred wrench problem and its solver data (see wbc.backends.wrench_problem)."},
    {"momentum_rate", (PyCFunction)(void (*)(void))momentum_rate, METH_FASTCALL,
     "One step of the momentum task (see wbc.tasks.MomentumTask)."},
    {"stationarity", (PyCFunction)(void (*)(void))stationarity, METH_FASTCALL,
     "Relative KKT stationarity residual (see wbc.backends.wrench_problem.stationarity)."},
    {"contact_wrenches", (PyCFunction)(void (*)(void))contact_wrenches, METH_FASTCALL,
     "phi(xi) and Phi(xi) of one stacked xi (see wbc.parametrization)."},
    {"jerk_rate", (PyCFunction)(void (*)(void))jerk_rate, METH_FASTCALL,
     "The linear algebra of one jerk-law step (see wbc.backends.jerk)."},
    {"jerk_step", (PyCFunction)(void (*)(void))jerk_step, METH_FASTCALL,
     "A whole jerk-law step without regularisation: rate, integration, phi (see JerkBackend)."},
    {"jerk_integrate", (PyCFunction)(void (*)(void))jerk_integrate, METH_FASTCALL,
     "The saturation and integration that end a jerk-law step (see wbc.backends.jerk)."},
    {"snapshot_terms", (PyCFunction)(void (*)(void))snapshot_terms, METH_FASTCALL,
     "The snapshot's arrays and its feet's kinematics (see RobotModel.snapshot)."},
    {"stack_contacts", (PyCFunction)(void (*)(void))stack_contacts, METH_FASTCALL,
     "The stacked kinematics of the active contacts (see wbc.torques.contact_set)."},
    {"affine_wrenches", (PyCFunction)(void (*)(void))affine_wrenches, METH_FASTCALL,
     "f = f_u + Z x of a solver's x and its largest entry (see WrenchBackend._check)."},
    {"linear_violation", (PyCFunction)(void (*)(void))linear_violation, METH_FASTCALL,
     "The largest violation of the rows M f <= r (see QPBackend)."},
    {"k_violation", (PyCFunction)(void (*)(void))k_violation, METH_FASTCALL,
     "The largest violation of K by stacked wrenches (see SOCPBackend)."},
    {"all_finite", (PyCFunction)(void (*)(void))all_finite_kernel, METH_FASTCALL,
     "Whether every entry of a float64 array is finite (see JerkBackend.choose)."},
    {"stack_wrenches", (PyCFunction)(void (*)(void))stack_wrenches, METH_FASTCALL,
     "The measured wrenches of the active feet, stacked (see Controller.step)."},
    {"split_wrenches", (PyCFunction)(void (*)(void))split_wrenches, METH_FASTCALL,
     "Stacked wrenches as a dict of per-foot arrays (see wbc.torques.ContactSet.split)."},
    {"torques_and_violation", (PyCFunction)(void (*)(void))torques_and_violation, METH_FASTCALL,
     "tau = gain f + offset and the largest violation of K by f (see Controller.step)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef kernels_module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "wbc._kernels",
    .m_doc = "Compiled kernels of the shared control step (internal: use wbc.torques and "
             "wbc.robot).",
    .m_size = -1,
    .m_methods = methods,
};

PyMODINIT_FUNC PyInit__kernels(void) {
    import_array();
    PyObject *m = PyModule_Create(&kernels_module);
    if (m == NULL) {
        return NULL;
    }
    if (PyModule_AddIntConstant(m, "NOT_POSITIVE_DEFINITE", TORQUE_MAP_NOT_POSITIVE_DEFINITE) ||
        PyModule_AddIntConstant(m, "NOT_CERTIFIED", TORQUE_MAP_NOT_CERTIFIED) ||
        PyModule_AddIntConstant(m, "RANK_DEFICIENT", PROBLEM_RANK_DEFICIENT) ||
        PyModule_AddIntConstant(m, "SINGULAR", PROBLEM_SINGULAR) ||
        PyModule_AddIntConstant(m, "NOT_FINITE", PROBLEM_NOT_FINITE) ||
        PyModule_AddIntConstant(m, "DECLINED", JERK_DECLINED)) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
