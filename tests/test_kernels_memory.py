"""The compiled kernels hold no memory and no reference after they return, on success and on
every error path.

The kernels manage their references by hand; a missed ``Py_DECREF`` leaks an array (or a
whole result tuple) per call, which a closed loop of 10^5 steps would turn into hundreds of
megabytes without any result changing, and a missed ``Py_DECREF`` of an argument leaks a
reference that no memory count shows. The kernels' arguments are taken from real control
steps (every backend that calls them, both supports), then each kernel is called repeatedly
with them and with each argument (and each field of a frame source or FootState) replaced in
turn by a wrong value or by one the kernel converts. Python objects and numpy data are
counted with tracemalloc, the kernels' own scratch on the C heap with glibc's ``mallinfo2``
(not counted where the C library has none), references with ``sys.getrefcount``.

Deleting any one reachable release statement of ``wbc/_kernels.c`` makes this test fail
(docs/bench.md lists the check); the releases it cannot reach run only when an allocation
fails.
"""

from __future__ import annotations

import ctypes
import gc
import math
import sys
import tracemalloc
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from wbc import _kernels
from wbc.backends import Controller, make_backend
from wbc.backends.base import Backend, WrenchRequest
from wbc.backends.jerk import JerkBackend
from wbc.bench.cases import make_case
from wbc.bench.floor import SharedPathFloor
from wbc.bench.steps import foot_cones
from wbc.robot import Robot

KERNELS = sorted(
    name for name in dir(_kernels) if not name.startswith("_") and callable(getattr(_kernels, name))
)
CALLS = 300
#: Bytes a loop of CALLS calls may gain, traced (Python objects, numpy data) or on the C heap
#: (the kernels' scratch): a leak of the smallest object per call (a float, 24 bytes) gains
#: 4.8 kB once the interpreter's free list of floats (100) is used up; the allocators' own
#: bookkeeping settles within ~100 bytes.
SLACK_BYTES = 1024


BAD_VALUES = (None, "x", np.zeros(3), np.zeros((2, 2)), np.zeros(6, dtype=np.int32))
BACKENDS: tuple[Callable[[], Backend], ...] = (
    lambda: make_backend("jerk"),
    lambda: make_backend("jerk", k_e=1.0),
    lambda: make_backend("jerk", tangential="radial"),
    lambda: make_backend("qp"),
    lambda: make_backend("socp", solver="clarabel"),
    SharedPathFloor,
)


class _MallInfo2(ctypes.Structure):
    """glibc's ``struct mallinfo2``."""

    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena", "ordblks", "smblks", "hblks", "hblkhd",
            "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost",
        )
    ]  # fmt: skip


# bound once: a CDLL made per call allocates on the C heap itself
_MALLINFO2 = getattr(ctypes.CDLL(None), "mallinfo2", None)
if _MALLINFO2 is not None:
    _MALLINFO2.restype = _MallInfo2


def _c_heap_bytes() -> int:
    """Bytes in use on the C heap (small chunks plus mmapped ones); 0 without glibc."""
    if _MALLINFO2 is None:
        return 0
    info = _MALLINFO2()
    return int(info.uordblks + info.hblkhd)


@pytest.fixture(scope="module")
def kernel_arguments(icub: Robot) -> dict[str, tuple[object, ...]]:
    """The first arguments each kernel was called with in a few steps of every backend, both
    supports, and by the jerk law in parts (``JerkBackend.rate``); ``jerk_integrate``, which
    only a declined step calls, gets arguments of its own."""
    captured: dict[str, tuple[object, ...]] = {}
    original = {name: getattr(_kernels, name) for name in KERNELS}

    def recording(name: str) -> Callable[..., object]:
        def call(*args: object) -> object:
            captured.setdefault(name, args)
            return original[name](*args)

        return call

    model, cones = icub.model, foot_cones(icub)
    with pytest.MonkeyPatch.context() as patch:
        for name in KERNELS:
            patch.setattr(_kernels, name, recording(name))
        for support in ("two_feet", "one_foot"):
            case = make_case(model, support, cones, n_states=4)
            for make in BACKENDS:
                controller = Controller(model, make(), cones)
                requests: list[WrenchRequest] = []
                patch.setattr(controller.backend, "choose", _keeping(controller.backend, requests))
                measured = dict(case.measured)
                for k in range(3):
                    state = model.snapshot(case.qs[k], case.vs[k])
                    output = controller.step(state, measured, case.reference, case.active, 0.01)
                    measured.update(output.wrenches)
                if isinstance(controller.backend, JerkBackend):
                    controller.backend.rate(requests[-1])  # the law in parts: jerk_rate
    xi, xi_dot = np.zeros(6), np.linspace(-1.0, 1.0, 6)
    captured["jerk_integrate"] = (xi, xi_dot, 0.5, 0.01, np.zeros(6), np.ones(6))
    return captured


def _keeping(backend: Backend, requests: list[WrenchRequest]) -> Callable[..., object]:
    """``backend.choose`` that also appends each request to ``requests``."""
    choose = backend.choose

    def call(request: WrenchRequest) -> object:
        requests.append(request)
        return choose(request)

    return call


def _call_repeatedly(
    kernel: Callable[..., object], args: tuple[object, ...], calls: int = CALLS
) -> None:
    for _ in range(calls):
        try:
            kernel(*args)
        except Exception:  # what is raised is tested elsewhere; here only what is kept
            pass


def _assert_keeps_nothing(label: str, kernel: Callable[..., object], args: tuple[object, ...]):
    """Fail when CALLS calls of ``kernel(*args)`` keep memory, or a reference to an argument
    or to an entry of one.

    Entries count because a leaked result or scratch tuple that holds only entries of the
    arguments (a FootState of the snapshot's dict, say) is served from the interpreter's
    free list of tuples: no memory count sees it, their references do. The C heap is counted
    in a loop of its own: tracemalloc keeps its traces there.
    """
    tracked = []
    for argument in args:
        tracked.append(argument)
        if isinstance(argument, tuple | list):
            tracked.extend(argument)
        elif isinstance(argument, dict):
            tracked.extend(argument.values())
    # small ints, None and strings are shared by the interpreter: their counts move anyway;
    # the exception types a kernel raises are watched (PyErr_Fetch hands out a reference)
    tracked = [x for x in tracked if isinstance(x, np.ndarray | tuple | dict | list)]
    tracked += [TypeError, ValueError, KeyError, IndexError, OverflowError, RuntimeError]
    references = [sys.getrefcount(x) for x in tracked]
    # No collection during the loops: the kernels make no reference cycles, and a collection
    # of the whole interpreter per loop (~20 ms with pinocchio, MuJoCo and the solvers
    # loaded) would cost most of the test.
    gc.disable()
    try:
        heap = _c_heap_bytes()
        _call_repeatedly(kernel, args)
        heap_gained = _c_heap_bytes() - heap
        tracemalloc.start()
        try:
            before = tracemalloc.get_traced_memory()[0]
            _call_repeatedly(kernel, args)
            gained = tracemalloc.get_traced_memory()[0] - before
        finally:
            tracemalloc.stop()
    finally:
        gc.enable()
    assert heap_gained <= SLACK_BYTES, f"{label}: {heap_gained} bytes of C heap kept"
    assert gained <= SLACK_BYTES, f"{label}: {gained} traced bytes kept after {CALLS} calls"
    after = [sys.getrefcount(x) for x in tracked]  # counted as before: same temporaries
    changed = [(k, b - a) for k, (a, b) in enumerate(zip(references, after, strict=True)) if b != a]
    assert not changed, f"{label}: references of (argument or entry, gained) {changed}"


def test_every_kernel_is_exercised(kernel_arguments: dict[str, tuple[object, ...]]) -> None:
    assert set(kernel_arguments) == set(KERNELS)


class _Unconvertible:
    """An argument whose conversion to an array raises from Python code (a traceback)."""

    def __array__(self, *args: object, **kwargs: object) -> np.ndarray:
        raise ValueError("no array here")


def _variants(argument: object) -> tuple[object, ...]:
    """Values to put in the place of ``argument``: of the wrong kind or shape; of its own type
    and shape but refused or declined by the kernel (entries -1: an index out of range, a
    negative size or gain; NaN); and of another type with the same entries, which a kernel
    that reads floats converts (a list, float32), so that the converted copy must be freed on
    success too."""
    variants: list[object] = [*BAD_VALUES, _Unconvertible()]
    if isinstance(argument, np.ndarray):
        variants += [np.full_like(argument, -1), argument.tolist()]
        if argument.dtype.kind == "f":
            variants += [np.full_like(argument, np.nan), argument.astype(np.float32)]
    elif isinstance(argument, int | float) and not isinstance(argument, bool):
        variants += [type(argument)(-1), math.nan]
    return tuple(variants)


def _replaced(items: tuple, index: int, value: object) -> tuple:
    """``items`` with entry ``index`` replaced, of the same type (a NamedTuple stays one)."""
    changed = (*items[:index], value, *items[index + 1 :])
    return type(items)(*changed) if hasattr(items, "_fields") else changed


def _argument_variants(args: tuple[object, ...]) -> Iterator[tuple[str, tuple[object, ...]]]:
    """``args`` with one argument replaced by each of its variants, and one entry of a
    container argument replaced likewise: a field of a frame source of ``snapshot_terms``, of
    a FootState of ``stack_contacts``, a wrench of ``stack_wrenches``."""
    for position, argument in enumerate(args):
        for variant in _variants(argument):
            yield f"argument {position} = {variant!r}", _replaced(args, position, variant)
        if isinstance(argument, dict):
            entries = [(key, value) for key, value in argument.items() if isinstance(value, tuple)]
            if entries:  # FootStates: each field of the first one
                key, fields = entries[0]
                for field, value in enumerate(fields):
                    for variant in _variants(value):
                        replaced = {**argument, key: _replaced(fields, field, variant)}
                        label = f"argument {position}[{key!r}][{field}] = {variant!r}"
                        yield label, _replaced(args, position, replaced)
            else:  # wrenches by foot
                key = next(iter(argument))
                for variant in _variants(argument[key]):
                    label = f"argument {position}[{key!r}] = {variant!r}"
                    yield label, _replaced(args, position, {**argument, key: variant})
        elif isinstance(argument, tuple) and argument and isinstance(argument[0], tuple):
            name, source = argument[0]  # (name, _FrameSource) pairs: each field of the first
            for field, value in enumerate(source):
                for variant in _variants(value):
                    pairs = _replaced(argument, 0, (name, _replaced(source, field, variant)))
                    yield (
                        f"argument {position}[0][{field}] = {variant!r}",
                        (_replaced(args, position, pairs)),
                    )


@pytest.mark.parametrize("name", KERNELS)
def test_a_kernel_keeps_nothing(name: str, kernel_arguments: dict[str, tuple[object, ...]]) -> None:
    kernel, args = getattr(_kernels, name), kernel_arguments[name]
    kernel(*args)  # first call: lazy caches (numpy's, the interpreter's) fill here
    _assert_keeps_nothing(f"{name} with its step's arguments", kernel, args)
    for label, changed in _argument_variants(args):
        _call_repeatedly(kernel, changed, 2)  # caches of the error path (exception types)
        _assert_keeps_nothing(f"{name} with {label}", kernel, changed)
