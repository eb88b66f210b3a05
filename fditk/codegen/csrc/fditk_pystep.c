/* fditk_pystep: the online residual step called from Python without a per-call allocation.
 *
 * A Stepper holds the address of a generated library's fditk_residual_step, its state
 * (fditk_residual_state, allocated by the caller), the joint count and a preallocated
 * float64 array r.  Stepper.step(t, q, dq, tau) reads q, dq, tau through the buffer
 * protocol (float64, C-contiguous, nv values: no copy), calls the C step (which checks
 * finiteness, time and gain step and refuses a sample before the state changes) and
 * returns r.  Anything else (another type, a refused sample) goes to the Python
 * fallback(code, t, q, dq, tau), whose result is returned: it converts or raises the
 * error naming the problem.  Robot-independent: built once per Python. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

typedef int (*fditk_step_fn)(void *st, double t, const double *q, const double *dq,
                             const double *tau, double *r);

typedef struct {
  PyObject_HEAD
  fditk_step_fn fn;
  void *st;
  Py_ssize_t nv;
  PyObject *r;         /* float64 (nv,) array returned on success */
  double *r_data;
  double scratch[64];  /* r as the step writes it (NaN on an overflow): copied on success */
  PyObject *fallback;
  PyObject *keep;      /* whatever owns the state */
} Stepper;

#define FDITK_CONVERT 1 /* fallback code: an argument is not a float64 vector of nv values */

static int get_vector(PyObject *o, Py_ssize_t nv, Py_buffer *b) {
  if (PyObject_GetBuffer(o, b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
    PyErr_Clear();
    return -1;
  }
  if (b->ndim != 1 || b->shape[0] != nv || b->itemsize != 8 || !b->format ||
      strcmp(b->format, "d") != 0) {
    PyBuffer_Release(b);
    return -1;
  }
  return 0;
}

static PyObject *call_fallback(Stepper *self, long code, PyObject *const *args) {
  PyObject *c = PyLong_FromLong(code), *res;
  if (!c) return NULL;
  res = PyObject_CallFunctionObjArgs(self->fallback, c, args[0], args[1], args[2], args[3],
                                     NULL);
  Py_DECREF(c);
  return res;
}

static PyObject *Stepper_step(Stepper *self, PyObject *const *args, Py_ssize_t nargs) {
  Py_buffer bq, bdq, btau;
  double t;
  int code;
  if (nargs != 4) {
    PyErr_SetString(PyExc_TypeError, "step(t, q, dq, tau) takes 4 arguments");
    return NULL;
  }
  if (PyFloat_CheckExact(args[0])) {
    t = PyFloat_AS_DOUBLE(args[0]);
  } else {
    t = PyFloat_AsDouble(args[0]);
    if (t == -1.0 && PyErr_Occurred()) {
      PyErr_Clear();
      return call_fallback(self, FDITK_CONVERT, args);
    }
  }
  if (get_vector(args[1], self->nv, &bq)) return call_fallback(self, FDITK_CONVERT, args);
  if (get_vector(args[2], self->nv, &bdq)) {
    PyBuffer_Release(&bq);
    return call_fallback(self, FDITK_CONVERT, args);
  }
  if (get_vector(args[3], self->nv, &btau)) {
    PyBuffer_Release(&bq);
    PyBuffer_Release(&bdq);
    return call_fallback(self, FDITK_CONVERT, args);
  }
  code = self->fn(self->st, t, (const double *)bq.buf, (const double *)bdq.buf,
                  (const double *)btau.buf, self->scratch);
  PyBuffer_Release(&bq);
  PyBuffer_Release(&bdq);
  PyBuffer_Release(&btau);
  if (code) return call_fallback(self, code, args);
  memcpy(self->r_data, self->scratch, sizeof(double) * (size_t)self->nv);
  Py_INCREF(self->r);
  return self->r;
}

static int Stepper_init(Stepper *self, PyObject *args, PyObject *kwds) {
  unsigned long long fn, st;
  Py_ssize_t nv;
  PyObject *r, *fallback, *keep;
  Py_buffer br;
  if (!PyArg_ParseTuple(args, "KKnOOO", &fn, &st, &nv, &r, &fallback, &keep)) return -1;
  if (nv < 1 || nv > 64 || !fn || !st) {
    PyErr_SetString(PyExc_ValueError, "Stepper: need a step, a state and 1..64 joints");
    return -1;
  }
  if (get_vector(r, nv, &br)) {
    PyErr_SetString(PyExc_ValueError, "Stepper: r must be a float64 array of nv values");
    return -1;
  }
  self->r_data = (double *)br.buf;   /* the array r is kept alive below */
  PyBuffer_Release(&br);
  self->fn = (fditk_step_fn)(uintptr_t)fn;
  self->st = (void *)(uintptr_t)st;
  self->nv = nv;
  Py_INCREF(r);
  Py_XSETREF(self->r, r);
  Py_INCREF(fallback);
  Py_XSETREF(self->fallback, fallback);
  Py_INCREF(keep);
  Py_XSETREF(self->keep, keep);
  return 0;
}

static void Stepper_dealloc(Stepper *self) {
  Py_XDECREF(self->r);
  Py_XDECREF(self->fallback);
  Py_XDECREF(self->keep);
  Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyMethodDef Stepper_methods[] = {
    {"step", (PyCFunction)(void (*)(void))Stepper_step, METH_FASTCALL,
     "step(t, q, dq, tau) -> r: one sample of the online residual"},
    {NULL, NULL, 0, NULL}};

static PyTypeObject StepperType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "fditk_pystep.Stepper",
    .tp_basicsize = sizeof(Stepper),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Stepper_init,
    .tp_dealloc = (destructor)Stepper_dealloc,
    .tp_methods = Stepper_methods,
    .tp_doc = "Stepper(step_address, state_address, nv, r, fallback, keep)",
};

static struct PyModuleDef fditk_pystep_module = {
    PyModuleDef_HEAD_INIT, "fditk_pystep", "fditk's online residual step", -1, NULL};

PyMODINIT_FUNC PyInit_fditk_pystep(void) {
  PyObject *m;
  if (PyType_Ready(&StepperType) < 0) return NULL;
  m = PyModule_Create(&fditk_pystep_module);
  if (!m) return NULL;
  Py_INCREF(&StepperType);
  if (PyModule_AddObject(m, "Stepper", (PyObject *)&StepperType) < 0) {
    Py_DECREF(&StepperType);
    Py_DECREF(m);
    return NULL;
  }
  return m;
}
