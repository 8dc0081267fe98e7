/* The canonical decoder's pass in C: every message checked against its event's canonical form, and each
 * field's value located, in one pass over the bytes, with the GIL released.
 *
 * It accepts exactly what the full-message pattern of sgim_repro/archive/columns.py accepts (that module's
 * docstring; `_canonical_form`): per field in key order, its literal text ('{"name":' for the first, ',"name":'
 * after), then its token; then '}' and the end of the message. Tokens, by kind code:
 *   'i' int      -?(0|[1-9][0-9]*), parsed here to int64 (beyond 64 bits: not canonical, the general
 *                decoder decides, as when polars' cast fails)
 *   'f' float    int(\.[0-9]+)?([eE][+-]?[0-9]{1,3})?, its text kept for polars' cast
 *   's' str      "[printable ASCII but " and \]*", its text (without the quotes) kept
 *   'b' bool     true|false, as a byte 0/1
 *   'n' int?     int or null: int64 and an Arrow validity bitmap
 *   'v' vec      \[(float(,float)*)?\], each number's text kept, with the offsets of each message's numbers
 *   'p' packed   "[A-Za-z0-9+/]*={0,2}", its text kept (schema 3's base64 vectors)
 * Kept texts are Arrow string views (16 bytes each: a length, then the text itself if it is 12 bytes or
 * less, else its first 4 bytes, a buffer index and an offset) into a data buffer made here: one per 's'
 * field (it becomes a table column, so it holds its own strings only) and one shared by the others (their
 * texts are cast and dropped).
 *
 * scan(sources, count, kinds, literals, ends) -> None (a message is not canonical) or (fields, data) where
 *   sources  a list of: a list of bytes (one message each), or a tuple (views, data buffers) of an Arrow
 *            binary view array (offset 0, no nulls)
 *   count    the number of messages over all sources
 *   kinds    bytes, one kind code per field, in key order
 *   literals bytes, the fields' literal texts one after the other
 *   ends     bytes, little-endian uint32 per field: where its literal ends in `literals`
 *   fields   per field: 'i' an int64 buffer; 'b' a uint8 buffer; 'n' (int64 buffer, bitmap, null count);
 *            'f', 'p' a views buffer (into data[0]); 's' (views buffer, its own data buffer);
 *            'v' (views buffer of the numbers, into data[0], int64 offsets buffer of count + 1)
 *   data     the shared data buffer
 * Buffers are objects of type Buffer (the buffer protocol, read-only), owning their memory.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* ---- an owned, read-only block of memory with the buffer protocol ---- */

typedef struct {
    PyObject_HEAD
    char *data;
    Py_ssize_t size;
} Buffer;

static void Buffer_dealloc(Buffer *self) {
    free(self->data);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int Buffer_getbuffer(Buffer *self, Py_buffer *view, int flags) {
    return PyBuffer_FillInfo(view, (PyObject *)self, self->data ? self->data : "", self->size, 1, flags);
}

static Py_ssize_t Buffer_len(Buffer *self) { return self->size; }

static PyBufferProcs Buffer_as_buffer = {(getbufferproc)Buffer_getbuffer, NULL};
static PySequenceMethods Buffer_as_sequence = {.sq_length = (lenfunc)Buffer_len};

static PyTypeObject BufferType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "sgim_repro.archive._scan.Buffer",
    .tp_basicsize = sizeof(Buffer),
    .tp_dealloc = (destructor)Buffer_dealloc,
    .tp_as_buffer = &Buffer_as_buffer,
    .tp_as_sequence = &Buffer_as_sequence,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "memory made by the scan (read-only, the buffer protocol)",
};

/* A Buffer owning `data` (malloc'd, `size` bytes used), shrunk to its size (a column may keep it as long as
 * the table lives: none of the room it was given up front may stay with it); frees `data` on failure. */
static PyObject *own(char *data, Py_ssize_t size) {
    Buffer *b = PyObject_New(Buffer, &BufferType);
    if (b == NULL) {
        free(data);
        return NULL;
    }
    if (size == 0) {
        free(data);
        data = NULL;
    } else {
        char *shrunk = realloc(data, (size_t)size);
        data = shrunk ? shrunk : data;
    }
    b->data = data;
    b->size = size;
    return (PyObject *)b;
}

/* ---- the scan, without the GIL ---- */

typedef struct {
    const uint8_t *p;
    Py_ssize_t n;
} Msg;

typedef struct {     /* a growing data buffer of kept texts */
    char *data;
    size_t size, cap; /* cap: never exceeded (sized for the worst case up front) */
} Data;

typedef struct {
    char kind;
    const uint8_t *lit;
    size_t nlit;
    uint8_t *views;   /* 's' 'f' 'p' 'v': 16 bytes per text */
    int64_t *ints;    /* 'i' 'n' */
    uint8_t *bools;   /* 'b' */
    uint8_t *valid;   /* 'n': bitmap */
    Py_ssize_t nulls; /* 'n' */
    int64_t *offsets; /* 'v': count + 1 */
    size_t nviews, capviews; /* 'v': numbers so far, room */
    Data *data;       /* where its texts go */
} Field;

static inline int is_digit(uint8_t c) { return c >= '0' && c <= '9'; }

/* The end of an integer token at p (e: the message's end), or NULL. */
static inline const uint8_t *integer(const uint8_t *p, const uint8_t *e) {
    if (p < e && *p == '-') p++;
    if (p >= e) return NULL;
    if (*p == '0') return p + 1;
    if (*p < '1' || *p > '9') return NULL;
    p++;
    while (p < e && is_digit(*p)) p++;
    return p;
}

static inline const uint8_t *number(const uint8_t *p, const uint8_t *e) {
    p = integer(p, e);
    if (p == NULL) return NULL;
    if (p < e && *p == '.') {
        const uint8_t *q = ++p;
        while (p < e && is_digit(*p)) p++;
        if (p == q) return NULL;
    }
    if (p < e && (*p == 'e' || *p == 'E')) {
        p++;
        if (p < e && (*p == '+' || *p == '-')) p++;
        const uint8_t *q = p;
        while (p < e && is_digit(*p) && p - q < 4) p++;
        if (p == q || p - q > 3) return NULL;
    }
    return p;
}

/* The int64 of an integer token [p, e), or 0 if it is beyond 64 bits. */
static inline int to_int64(const uint8_t *p, const uint8_t *e, int64_t *out) {
    int neg = *p == '-';
    p += neg;
    uint64_t v = 0;
    for (; p < e; p++) {
        uint64_t d = (uint64_t)(*p - '0');
        if (v > (UINT64_MAX - d) / 10) return 0;
        v = v * 10 + d;
    }
    if (neg) {
        if (v > (uint64_t)INT64_MAX + 1) return 0;
        *out = v == (uint64_t)INT64_MAX + 1 ? INT64_MIN : -(int64_t)v;
    } else {
        if (v > (uint64_t)INT64_MAX) return 0;
        *out = (int64_t)v;
    }
    return 1;
}

/* Arrow's view of the text [p, p + n) at `view`, its bytes appended to `d` if it is longer than 12. */
static inline void keep(uint8_t *view, const uint8_t *p, size_t n, Data *d) {
    uint32_t len = (uint32_t)n;
    memset(view, 0, 16);
    memcpy(view, &len, 4);
    if (n <= 12) {
        memcpy(view + 4, p, n);
        return;
    }
    uint32_t buffer = 0, offset = (uint32_t)d->size;
    memcpy(view + 4, p, 4);
    memcpy(view + 8, &buffer, 4);
    memcpy(view + 12, &offset, 4);
    memcpy(d->data + d->size, p, n);
    d->size += n;
}

/* 1 if every message is canonical (the fields filled), 0 if one is not, -1 out of memory. */
static int scan_all(const Msg *msgs, Py_ssize_t count, Field *fields, int nfields) {
    for (Py_ssize_t i = 0; i < count; i++) {
        const uint8_t *p = msgs[i].p, *e = p + msgs[i].n;
        for (int f = 0; f < nfields; f++) {
            Field *fd = &fields[f];
            if ((size_t)(e - p) < fd->nlit || memcmp(p, fd->lit, fd->nlit) != 0) return 0;
            p += fd->nlit;
            const uint8_t *q;
            switch (fd->kind) {
            case 'i':
                q = integer(p, e);
                if (q == NULL || !to_int64(p, q, &fd->ints[i])) return 0;
                p = q;
                break;
            case 'n':
                if (e - p >= 4 && memcmp(p, "null", 4) == 0) {
                    fd->ints[i] = 0;
                    fd->nulls++;
                    p += 4;
                    break;
                }
                q = integer(p, e);
                if (q == NULL || !to_int64(p, q, &fd->ints[i])) return 0;
                fd->valid[i >> 3] |= (uint8_t)(1u << (i & 7));
                p = q;
                break;
            case 'f':
                q = number(p, e);
                if (q == NULL) return 0;
                keep(fd->views + 16 * i, p, (size_t)(q - p), fd->data);
                p = q;
                break;
            case 'b':
                if (e - p >= 4 && memcmp(p, "true", 4) == 0) {
                    fd->bools[i] = 1;
                    p += 4;
                } else if (e - p >= 5 && memcmp(p, "false", 5) == 0) {
                    fd->bools[i] = 0;
                    p += 5;
                } else
                    return 0;
                break;
            case 's':
            case 'p':
                if (p >= e || *p != '"') return 0;
                q = ++p;
                if (fd->kind == 's') {
                    while (q < e && *q >= ' ' && *q <= '~' && *q != '"' && *q != '\\') q++;
                } else {
                    while (q < e && ((*q >= 'A' && *q <= 'Z') || (*q >= 'a' && *q <= 'z') || is_digit(*q) ||
                                     *q == '+' || *q == '/'))
                        q++;
                    for (int pad = 0; pad < 2 && q < e && *q == '='; pad++) q++;
                }
                if (q >= e || *q != '"') return 0;
                keep(fd->views + 16 * i, p, (size_t)(q - p), fd->data);
                p = q + 1;
                break;
            case 'v':
                if (p >= e || *p != '[') return 0;
                p++;
                if (p < e && *p == ']') {
                    p++;
                } else {
                    for (;;) {
                        q = number(p, e);
                        if (q == NULL) return 0;
                        if (fd->nviews == fd->capviews) { /* past the estimate: grown (copied) */
                            size_t cap = 2 * fd->capviews;
                            uint8_t *grown = realloc(fd->views, 16 * cap);
                            if (grown == NULL) return -1;
                            fd->views = grown;
                            fd->capviews = cap;
                        }
                        keep(fd->views + 16 * fd->nviews++, p, (size_t)(q - p), fd->data);
                        p = q;
                        if (p < e && *p == ',') {
                            p++;
                            continue;
                        }
                        if (p < e && *p == ']') {
                            p++;
                            break;
                        }
                        return 0;
                    }
                }
                fd->offsets[i + 1] = (int64_t)fd->nviews;
                break;
            default:
                return 0;
            }
        }
        if (p + 1 != e || *p != '}') return 0;
    }
    return 1;
}

/* ---- scan(): arguments in, buffers out ---- */

static void free_fields(Field *fields, int nfields, Data *datas, int ndatas) {
    for (int f = 0; f < nfields; f++) {
        free(fields[f].views);
        free(fields[f].ints);
        free(fields[f].bools);
        free(fields[f].valid);
        free(fields[f].offsets);
    }
    for (int d = 0; d < ndatas; d++) free(datas[d].data);
}

/* The messages of `sources` into `msgs` (count of them); the buffers they point into held in `held`, and
 * copies of the lists of bytes (holding their messages while the GIL is released) appended to `alive`. */
static int collect(PyObject *sources, Msg *msgs, Py_ssize_t count, Py_buffer *held, Py_ssize_t *nheld,
                   PyObject *alive) {
    Py_ssize_t at = 0;
    for (Py_ssize_t s = 0; s < PyList_GET_SIZE(sources); s++) {
        PyObject *src = PyList_GET_ITEM(sources, s);
        if (PyList_Check(src)) {
            PyObject *copy = PyList_GetSlice(src, 0, PY_SSIZE_T_MAX);
            if (copy == NULL) return -1;
            int appended = PyList_Append(alive, copy);
            Py_DECREF(copy);
            if (appended < 0) return -1;
            for (Py_ssize_t j = 0; j < PyList_GET_SIZE(copy); j++) {
                PyObject *m = PyList_GET_ITEM(copy, j);
                if (!PyBytes_Check(m)) {
                    PyErr_SetString(PyExc_TypeError, "scan: a message is not bytes");
                    return -1;
                }
                if (at >= count) goto too_many;
                msgs[at].p = (const uint8_t *)PyBytes_AS_STRING(m);
                msgs[at++].n = PyBytes_GET_SIZE(m);
            }
            continue;
        }
        if (!PyTuple_Check(src) || PyTuple_GET_SIZE(src) != 2 || !PyTuple_Check(PyTuple_GET_ITEM(src, 1))) {
            PyErr_SetString(PyExc_TypeError, "scan: a source is neither a list of bytes nor (views, buffers)");
            return -1;
        }
        PyObject *bufs = PyTuple_GET_ITEM(src, 1);
        Py_ssize_t first = *nheld, nbufs = PyTuple_GET_SIZE(bufs);
        if (PyObject_GetBuffer(PyTuple_GET_ITEM(src, 0), &held[(*nheld)++], PyBUF_SIMPLE) < 0) {
            (*nheld)--;
            return -1;
        }
        for (Py_ssize_t b = 0; b < nbufs; b++) {
            if (PyObject_GetBuffer(PyTuple_GET_ITEM(bufs, b), &held[(*nheld)++], PyBUF_SIMPLE) < 0) {
                (*nheld)--;
                return -1;
            }
        }
        const uint8_t *views = held[first].buf;
        Py_ssize_t n = held[first].len / 16;
        for (Py_ssize_t j = 0; j < n; j++) {
            const uint8_t *v = views + 16 * j;
            int32_t len, buffer, offset;
            memcpy(&len, v, 4);
            if (at >= count) goto too_many;
            if (len < 0) goto bad_view;
            if (len <= 12) {
                msgs[at].p = v + 4;
            } else {
                memcpy(&buffer, v + 8, 4);
                memcpy(&offset, v + 12, 4);
                if (buffer < 0 || buffer >= nbufs || offset < 0 ||
                    (Py_ssize_t)offset + len > held[first + 1 + buffer].len)
                    goto bad_view;
                msgs[at].p = (const uint8_t *)held[first + 1 + buffer].buf + offset;
            }
            msgs[at++].n = len;
        }
    }
    if (at == count) return 0;
too_many:
    PyErr_SetString(PyExc_ValueError, "scan: the sources do not hold `count` messages");
    return -1;
bad_view:
    PyErr_SetString(PyExc_ValueError, "scan: a view outside its buffers");
    return -1;
}

#define MAX_SOURCES_BUFFERS 4096

static PyObject *scan(PyObject *self, PyObject *args) {
    PyObject *sources;
    Py_ssize_t count;
    const char *kinds, *lits, *ends;
    Py_ssize_t nkinds, nlits, nends;
    if (!PyArg_ParseTuple(args, "O!ny#y#y#", &PyList_Type, &sources, &count, &kinds, &nkinds, &lits, &nlits, &ends,
                          &nends))
        return NULL;
    if (count < 0 || nkinds == 0 || nkinds > 256 || nends != 4 * nkinds) {
        PyErr_SetString(PyExc_ValueError, "scan: bad count, kinds or ends");
        return NULL;
    }
    int nfields = (int)nkinds;
    Msg *msgs = malloc(sizeof(Msg) * (size_t)(count ? count : 1));
    Py_ssize_t nbuffers = 0;
    for (Py_ssize_t s = 0; s < PyList_GET_SIZE(sources); s++) {
        PyObject *src = PyList_GET_ITEM(sources, s);
        if (PyTuple_Check(src) && PyTuple_GET_SIZE(src) == 2 && PyTuple_Check(PyTuple_GET_ITEM(src, 1)))
            nbuffers += 1 + PyTuple_GET_SIZE(PyTuple_GET_ITEM(src, 1));
    }
    Py_buffer *held = calloc((size_t)(nbuffers ? nbuffers : 1), sizeof(Py_buffer));
    Field *fields = calloc((size_t)nfields, sizeof(Field));
    Data *datas = calloc((size_t)nfields + 1, sizeof(Data)); /* [0]: shared; then one per 's' field */
    Py_ssize_t nheld = 0;
    PyObject *out = NULL, *alive = PyList_New(0);
    int ndatas = 1, ok = -1;
    if (alive == NULL) goto done;
    if (msgs == NULL || held == NULL || fields == NULL || datas == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    if (collect(sources, msgs, count, held, &nheld, alive) < 0) goto done;
    size_t total = 0;
    for (Py_ssize_t i = 0; i < count; i++) total += (size_t)msgs[i].n;
    if (total > (size_t)INT32_MAX) { /* a view's offset is 32 bits */
        PyErr_SetString(PyExc_OverflowError, "scan: 2 GiB of messages or more in one call");
        goto done;
    }
    /* texts are disjoint pieces of the messages: `total` bytes hold all of any data buffer's */
    datas[0].cap = total;
    datas[0].data = malloc(total ? total : 1);
    if (datas[0].data == NULL) goto nomem;
    size_t n = (size_t)(count ? count : 1);
    for (int f = 0; f < nfields; f++) {
        Field *fd = &fields[f];
        uint32_t lo = 0, hi;
        if (f) memcpy(&lo, ends + 4 * (f - 1), 4);
        memcpy(&hi, ends + 4 * f, 4);
        if (hi < lo || hi > (uint32_t)nlits) {
            PyErr_SetString(PyExc_ValueError, "scan: bad ends");
            goto done;
        }
        fd->kind = kinds[f];
        fd->lit = (const uint8_t *)lits + lo;
        fd->nlit = hi - lo;
        fd->data = &datas[0];
        switch (fd->kind) {
        case 'i':
            fd->ints = malloc(8 * n);
            if (fd->ints == NULL) goto nomem;
            break;
        case 'n':
            fd->ints = malloc(8 * n);
            fd->valid = calloc((n + 7) / 8, 1);
            if (fd->ints == NULL || fd->valid == NULL) goto nomem;
            break;
        case 'b':
            fd->bools = malloc(n);
            if (fd->bools == NULL) goto nomem;
            break;
        case 's':
            fd->data = &datas[ndatas++];
            fd->data->cap = total;
            fd->data->data = malloc(total ? total : 1);
            if (fd->data->data == NULL) goto nomem;
            /* fall through */
        case 'f':
        case 'p':
            fd->views = malloc(16 * n);
            if (fd->views == NULL) goto nomem;
            break;
        case 'v':
            /* room for a number per 8 bytes of messages (the records' numbers take 15-25 bytes each with
             * their separator): grown if more come; only the pages written are touched, and the block is
             * shrunk to the numbers' views at the end */
            fd->capviews = total / 8 + 16;
            fd->offsets = calloc(n + 1, 8);
            fd->views = malloc(16 * fd->capviews);
            if (fd->offsets == NULL || fd->views == NULL) goto nomem;
            break;
        default:
            PyErr_Format(PyExc_ValueError, "scan: unknown kind code %c", fd->kind);
            goto done;
        }
    }
    Py_BEGIN_ALLOW_THREADS;
    ok = scan_all(msgs, count, fields, nfields);
    Py_END_ALLOW_THREADS;
    if (ok < 0) goto nomem;
    if (ok == 0) {
        out = Py_NewRef(Py_None);
        goto done;
    }
    PyObject *list = PyList_New(nfields);
    if (list == NULL) goto done;
    for (int f = 0; f < nfields; f++) {
        Field *fd = &fields[f];
        PyObject *item = NULL;
        switch (fd->kind) {
        case 'i':
            item = own((char *)fd->ints, 8 * count);
            fd->ints = NULL;
            break;
        case 'b':
            item = own((char *)fd->bools, count);
            fd->bools = NULL;
            break;
        case 'n': {
            PyObject *v = own((char *)fd->ints, 8 * count), *m = own((char *)fd->valid, (count + 7) / 8);
            fd->ints = NULL;
            fd->valid = NULL;
            item = v && m ? Py_BuildValue("(OOn)", v, m, fd->nulls) : NULL;
            Py_XDECREF(v);
            Py_XDECREF(m);
            break;
        }
        case 'f':
        case 'p':
            item = own((char *)fd->views, 16 * count);
            fd->views = NULL;
            break;
        case 's': {
            PyObject *v = own((char *)fd->views, 16 * count), *d = own(fd->data->data, (Py_ssize_t)fd->data->size);
            fd->views = NULL;
            fd->data->data = NULL;
            item = v && d ? PyTuple_Pack(2, v, d) : NULL;
            Py_XDECREF(v);
            Py_XDECREF(d);
            break;
        }
        case 'v': {
            PyObject *v = own((char *)fd->views, 16 * (Py_ssize_t)fd->nviews);
            PyObject *o = own((char *)fd->offsets, 8 * (count + 1));
            fd->views = NULL;
            fd->offsets = NULL;
            item = v && o ? PyTuple_Pack(2, v, o) : NULL;
            Py_XDECREF(v);
            Py_XDECREF(o);
            break;
        }
        }
        if (item == NULL) {
            Py_DECREF(list);
            goto done;
        }
        PyList_SET_ITEM(list, f, item);
    }
    PyObject *shared = own(datas[0].data, (Py_ssize_t)datas[0].size);
    datas[0].data = NULL;
    if (shared == NULL) {
        Py_DECREF(list);
        goto done;
    }
    out = PyTuple_Pack(2, list, shared);
    Py_DECREF(list);
    Py_DECREF(shared);
    goto done;
nomem:
    PyErr_NoMemory();
done:
    for (Py_ssize_t h = 0; h < nheld; h++) PyBuffer_Release(&held[h]);
    Py_XDECREF(alive);
    if (fields) free_fields(fields, nfields, datas, ndatas);
    else if (datas) free(datas[0].data);
    free(datas);
    free(fields);
    free(held);
    free(msgs);
    return out;
}

static PyMethodDef methods[] = {
    {"scan", scan, METH_VARARGS, "scan(sources, count, kinds, literals, ends): see the module's source."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_scan",
    "The canonical decoder's pass over the messages, in C (sgim_repro/archive/_scan.c says what it accepts).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__scan(void) {
    if (PyType_Ready(&BufferType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&BufferType);
    if (PyModule_AddObject(m, "Buffer", (PyObject *)&BufferType) < 0) {
        Py_DECREF(&BufferType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
