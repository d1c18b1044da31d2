"""OpenCL plumbing: the context and queue, and programs built from ``cl/`` with feature flags.

This is the only module that knows where the kernel sources live.  Programs are built
once per (context, source stem, flags) and memoised, with ``-cl-kernel-arg-info`` so that
each kernel's parameters can be read; :func:`kernel` memoises the kernel objects.

A launch is one call, :func:`run`: the program (a source stem and its ``-D`` flags), the
kernel's name, the size and the arguments.  It converts each argument to what the kernel
declares (numpy arrays become read-only device buffers of the parameter's element type,
Python and numpy scalars the parameter's numpy type, device arrays pass through), skips
launches of no work-items, and keeps the fixed work-group rule of :func:`launch`.  Arrays
that many launches share are uploaded once (:func:`device_args`).

The compiler's output is the project's business, not the user's: a build's log (and what
the compiler writes to the process's stderr meanwhile) goes to the ``aic_cl.opencl``
logger at debug level and stays readable through :func:`build_log`; pyopencl's
``CompilerWarning`` is not raised.  Every kernel builds with an empty log on every x86
CPU (``tests/test_kernel_builds.py``).  A build that fails raises
:class:`aic_cl.errors.KernelBuildError` naming the file, the flags and the log.

By default the context is PoCL's CPU device (the ``Portable Computing Language``
platform) that can compile: each candidate builds a one-line probe kernel first, so a PoCL
whose LLVM does not know the CPU ("unknown target CPU 'generic'") is passed over for another
PoCL installed beside it (:func:`default_device`).  ``PYOPENCL_CTX`` chooses another device,
as in pyopencl.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import sys
import tempfile
import threading
import warnings
from collections import deque
from dataclasses import dataclass
from importlib import resources

import numpy as np
import pyopencl as cl
import pyopencl.array as cla

from .errors import AicError, KernelBuildError

__all__ = ["cl_dir", "default_device", "pyopencl_test_selector", "get_context", "get_queue", "build_program",
           "build_log", "kernel", "flags_from_features", "launch", "run", "upload", "device_args", "columns"]

_POCL = "Portable Computing Language"
_lock = threading.Lock()
_log = logging.getLogger(__name__)


def cl_dir() -> str:
    """Folder of the ``*.cl`` / ``*.h`` kernel sources: inside the installed package, or
    the checkout's ``cl/`` when the package is imported from a source tree."""
    try:
        return str(resources.files("aic_cl.cl"))
    except ModuleNotFoundError:
        return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "cl")


#: the smallest kernel: a device that cannot build it cannot build any of aic_cl's
_PROBE = "__kernel void aic_probe(__global float *a) { a[get_global_id(0)] *= 2.0f; }"

#: what to do when no PoCL device can compile (the message of :func:`default_device`)
_NO_COMPILER_HINT = (
    "the PoCL that pip installs (3.0, LLVM 14) does not know CPUs newer than LLVM 14, such as AMD's "
    "family 1Ah (Zen 5); install a newer PoCL beside it, e.g. Debian's `apt install pocl-opencl-icd` "
    "(PoCL 3.1, LLVM 15), which aic_cl then picks on its own, or name a device with PYOPENCL_CTX")


def _probe_failure(dev: cl.Device) -> str | None:
    """None when ``dev`` builds :data:`_PROBE`, else the compiler's reason (its first line that
    says ``error``, or the exception's last line)."""
    _, text, _ = _quiet_build(cl.Context([dev]), _PROBE)
    if text is None:
        return None
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return next((ln for ln in lines if "error" in ln.lower() and "clBuildProgram" not in ln), lines[-1] if lines else "")


def _devices(platform, device_type=cl.device_type.ALL) -> list:
    """``platform``'s devices of ``device_type``; none when the platform cannot list them (a
    broken ICD beside a working PoCL must not stop the renderer)."""
    try:
        return platform.get_devices(device_type=device_type)
    except cl.Error:
        return []


def _candidates(platforms) -> list:
    """Every device of ``platforms`` in the order :func:`default_device` tries them: PoCL's
    CPU devices, then other platforms' CPUs, then the rest."""
    cpus = [d for p in platforms for d in _devices(p, cl.device_type.CPU)]
    pocl = [d for d in cpus if _POCL in d.platform.name]
    other = [d for d in cpus if _POCL not in d.platform.name]
    ids = {d.int_ptr for d in cpus}
    rest = [d for p in platforms for d in _devices(p) if d.int_ptr not in ids]
    return pocl + other + rest


def _label(dev: cl.Device) -> str:
    """``PoCL 3.1+debian 'pthread-...'`` or ``<platform> '<device>'``, for messages."""
    plat = " ".join(dev.platform.version.split()[2:4]) if _POCL in dev.platform.name else dev.platform.name
    return f"{plat} {dev.name!r}"


@functools.lru_cache(maxsize=None)
def default_device() -> cl.Device:
    """The device aic_cl renders on: the first PoCL CPU device (in the ICD loader's platform
    order) that compiles a kernel, else the first other CPU device that does, else any device
    that does.

    A device that fails the probe build is passed over: two PoCL installations can sit side by
    side (pip's and the system's), and one may not know the CPU.  Raises :class:`AicError`
    naming each device's reason when none compiles, and when there is no platform or device."""
    try:
        platforms = cl.get_platforms()
    except cl.Error as exc:  # no ICD loader / no platform
        raise AicError(f"no OpenCL platform found ({exc}); install PoCL with `pip install pyopencl[pocl]`") from None
    failures = []
    with _lock:  # the probe swaps file descriptor 2: one thread at a time
        for dev in _candidates(platforms):
            why = _probe_failure(dev)
            if why is None:
                if failures:
                    _log.debug("passed over %s", "; ".join(failures))
                return dev
            failures.append(f"{_label(dev)}: {why}")
    if not failures:
        raise AicError("no OpenCL device found; install PoCL with `pip install pyopencl[pocl]`")
    raise AicError("no OpenCL device here can compile kernels (" + "; ".join(failures) + "): " + _NO_COMPILER_HINT)


def pyopencl_test_selector() -> str:
    """``PYOPENCL_TEST``'s form (``"platform:device"``, as indices) of the renderer's device
    (:func:`get_context`'s), so that pyopencl's test fixtures run the kernel tests there."""
    dev = get_context().devices[0]
    platforms = cl.get_platforms()
    pi = next(i for i, p in enumerate(platforms) if p.int_ptr == dev.platform.int_ptr)
    di = next(i for i, d in enumerate(platforms[pi].get_devices()) if d.int_ptr == dev.int_ptr)
    return f"{pi}:{di}"


@functools.lru_cache(maxsize=None)
def get_context() -> cl.Context:
    """The process-wide OpenCL context: :func:`default_device` unless ``PYOPENCL_CTX`` names
    another device (as in pyopencl), which must then compile the probe kernel too."""
    choice = os.environ.get("PYOPENCL_CTX")
    if not choice:
        return cl.Context([default_device()])
    try:
        ctx = cl.create_some_context(interactive=False)
    except (cl.Error, RuntimeError, ValueError, IndexError) as exc:
        raise AicError(f"PYOPENCL_CTX={choice!r} names no usable OpenCL device ({exc})") from None
    with _lock:
        why = _probe_failure(ctx.devices[0])
    if why is not None:
        raise AicError(f"PYOPENCL_CTX={choice!r}: {_label(ctx.devices[0])} cannot compile kernels ({why}); "
                       + _NO_COMPILER_HINT.replace(", or name a device with PYOPENCL_CTX", ""))
    return ctx


@functools.lru_cache(maxsize=None)
def get_queue(ctx: cl.Context | None = None) -> cl.CommandQueue:
    """One in-order queue per context."""
    return cl.CommandQueue(ctx or get_context())


def flags_from_features(features: dict) -> tuple[str, ...]:
    """``-D`` flags for the truthy entries of a feature dict: ``{"omni_vpls": True}`` -> ``("-DAIC_OMNI_VPLS",)``.

    Non-boolean values become ``-DAIC_NAME=value``.  Sorted, so equal feature sets give
    equal flags (and hit the same memoised program).
    """
    out = []
    for name, value in sorted(features.items()):
        macro = "AIC_" + name.upper()
        if value is True:
            out.append(f"-D{macro}")
        elif value is False or value is None:
            continue
        else:
            out.append(f"-D{macro}={value}")
    return tuple(out)


_programs: dict = {}
_logs: dict = {}


@contextlib.contextmanager
def _stderr_captured():
    """Redirect the process's file descriptor 2 (where the compiler prints "N warnings
    generated.") to a temporary file for the block; yields a function that reads it."""
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        sys.stderr.flush()
        saved = os.dup(2)
        try:
            os.dup2(tmp.fileno(), 2)
            yield lambda: (tmp.seek(0), tmp.read().decode("utf-8", "replace"))[1]
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def _quiet_build(ctx: cl.Context, src: str, options=()) -> tuple:
    """Build ``src`` on ``ctx`` with pyopencl's ``CompilerWarning`` silenced and what the compiler
    prints on fd 2 captured: ``(program, None, printed)``, or ``(None, failure text, printed)``
    when it fails (the error and the compiler's output)."""
    with _stderr_captured() as chatter, warnings.catch_warnings():
        warnings.simplefilter("ignore", cl.CompilerWarning)
        try:
            prg = cl.Program(ctx, src).build(options=list(options))
        except cl.Error as exc:
            printed = chatter()
            return None, f"{exc}\n{printed}", printed
        return prg, None, chatter()


def _program_log(prg: cl.Program) -> str:
    logs = []
    for dev in prg.get_info(cl.program_info.DEVICES):
        text = prg.get_build_info(dev, cl.program_build_info.LOG) or ""
        if text.strip():
            logs.append(text.strip())
    return "\n".join(logs)


def build_program(ctx: cl.Context, stem: str, flags: tuple[str, ...] = ()) -> cl.Program:
    """Build ``cl/<stem>.cl`` with ``-I cl/`` and ``flags``; memoised per (context, stem, flags).

    Raises :class:`KernelBuildError` (file, flags, compiler log) when the compiler fails.
    """
    key = (ctx.int_ptr, stem, tuple(flags))
    with _lock:
        prg = _programs.get(key)
        if prg is None:
            path = os.path.join(cl_dir(), stem + ".cl")
            with open(path, encoding="utf-8") as fh:
                src = fh.read()
            # argument info (types, qualifiers) for run(); it adds metadata, not code
            options = ["-I", cl_dir(), "-cl-kernel-arg-info", *flags]
            prg, failed, printed = _quiet_build(ctx, src, options)
            if failed is not None:  # raised here, without pyopencl's error as context (unpicklable)
                raise KernelBuildError(path, tuple(flags), failed.strip())
            log = "\n".join(t for t in (_program_log(prg), printed.strip()) if t)
            if log:
                _log.debug("build log of %s (%s):\n%s", path, " ".join(flags) or "no flags", log)
            _programs[key], _logs[key] = prg, log
        return prg


def build_log(ctx: cl.Context, stem: str, flags: tuple[str, ...] = ()) -> str:
    """What the compiler said when building ``cl/<stem>.cl`` with ``flags`` (built if need
    be): the program's build log and what was printed meanwhile; empty for a clean build."""
    build_program(ctx, stem, flags)
    return _logs[(ctx.int_ptr, stem, tuple(flags))]


_kernels: dict = {}


def kernel(ctx: cl.Context, stem: str, name: str, flags: tuple[str, ...] = ()) -> cl.Kernel:
    """The kernel ``name`` of ``cl/<stem>.cl`` built with ``flags``, fetched once and reused.

    A kernel object holds its arguments, so callers that may run on several threads
    must not share it: the cache is per thread.
    """
    key = (ctx.int_ptr, stem, name, tuple(flags), threading.get_ident())
    k = _kernels.get(key)
    if k is None:
        k = cl.Kernel(build_program(ctx, stem, flags), name)
        _kernels[key] = k
    return k


def launch(queue: cl.CommandQueue, k: cl.Kernel, size: tuple[int, ...], local: tuple[int, ...] | None = None):
    """Enqueue ``k`` over at least ``size`` work-items with a fixed work-group size.

    The global size is rounded up to a multiple of ``local`` (kernels guard their bounds),
    so every launch of a kernel has the same work-group size: PoCL compiles a kernel once
    per work-group size, and letting it choose one per global size costs ~0.1 s of
    compilation for every new size (measured: 100 ms for each new receiver count of
    ``contrib_lum``, 3 ms once compiled).  Default: 64 along the first axis, 1 elsewhere.
    """
    if local is None:
        local = (64,) + (1,) * (len(size) - 1)
    glob = tuple(-(-int(n) // l) * l for n, l in zip(size, local))
    return cl.enqueue_nd_range_kernel(queue, k, glob, local)


# {{{ one call per launch

#: OpenCL scalar type names -> numpy
_TYPES = {"char": np.int8, "uchar": np.uint8, "short": np.int16, "ushort": np.uint16, "int": np.int32,
          "uint": np.uint32, "long": np.int64, "ulong": np.uint64, "float": np.float32, "double": np.float64}


@dataclass(frozen=True)
class _Param:
    """One kernel parameter as :func:`run` converts it: a scalar of ``dtype``, or a pointer to
    ``dtype`` elements (``width`` of them per vector element, 4 for ``float4``); ``const``
    pointers (``const`` or ``__constant``) may take host arrays.  ``lo``, ``hi``: an integer
    scalar's range."""

    name: str
    dtype: np.dtype
    pointer: bool
    const: bool
    width: int = 1
    lo: int = 0
    hi: int = 0

    def convert(self, ctx, kernel: str, a, uploads: list):
        """``a`` as ``set_args`` takes it (host arrays uploaded into ``uploads``)."""
        if self.pointer:
            if isinstance(a, cla.Array):
                if a.dtype != self.dtype:
                    raise TypeError(f"kernel {kernel}: {self.name} takes {self.dtype} elements, not a {a.dtype} array")
                return a.data
            if a is None or isinstance(a, cl.MemoryObjectHolder):
                return a
            if isinstance(a, np.ndarray):
                if not self.const:
                    raise TypeError(f"kernel {kernel}: {self.name} is written by the kernel; pass a device array, "
                                    f"not a host array")
                buf = self._upload(ctx, a)
                uploads.append(buf)
                return buf
            raise TypeError(f"kernel {kernel}: {self.name} takes an array, not {type(a).__name__}")
        if self.hi:  # an integer
            if not isinstance(a, (int, np.integer, np.bool_)):
                raise TypeError(f"kernel {kernel}: {self.name} is a {self.dtype}, not {type(a).__name__} {a!r}")
            if not self.lo <= a <= self.hi:
                raise OverflowError(f"kernel {kernel}: {self.name} = {int(a)} does not fit a {self.dtype}")
        elif not isinstance(a, (float, int, np.floating, np.integer)):
            raise TypeError(f"kernel {kernel}: {self.name} is a {self.dtype}, not {type(a).__name__} {a!r}")
        return self.dtype.type(a)

    def _upload(self, ctx, a: np.ndarray) -> cl.Buffer:
        a = np.ascontiguousarray(a, self.dtype).reshape(-1)
        if a.size % self.width:
            raise ValueError(f"parameter {self.name}: {a.size} {self.dtype} values are not whole vectors of "
                             f"{self.width}")
        if a.size == 0:  # OpenCL has no empty buffers; the kernel reads none of it
            a = np.zeros(self.width, self.dtype)
        return cl.Buffer(ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=a)


def _param(k: cl.Kernel, i: int) -> _Param:
    info = cl.kernel_arg_info
    name = k.get_arg_info(i, info.NAME)
    tname = k.get_arg_info(i, info.TYPE_NAME).strip()
    pointer = tname.endswith("*")
    base = tname.rstrip("*").strip()
    width = 1
    stem = base.rstrip("0123456789")
    if stem != base and stem in _TYPES:
        base, width = stem, int(base[len(stem):])
    if base not in _TYPES or (width > 1 and not pointer):
        raise TypeError(f"kernel {k.function_name}: parameter {name} of type {tname!r} is not supported by run()")
    const = bool(k.get_arg_info(i, info.TYPE_QUALIFIER) & cl.kernel_arg_type_qualifier.CONST) or \
        k.get_arg_info(i, info.ADDRESS_QUALIFIER) == cl.kernel_arg_address_qualifier.CONSTANT
    dtype = np.dtype(_TYPES[base])
    lo, hi = (int(np.iinfo(dtype).min), int(np.iinfo(dtype).max)) if dtype.kind in "iu" and not pointer else (0, 0)
    return _Param(name, dtype, pointer, const, width, lo, hi)


_params: dict = {}
_pending = threading.local()  # (event, uploads) of this thread's launches that may still run


def _signature(k: cl.Kernel) -> tuple[_Param, ...]:
    """The parameters of ``k``, read once; the kernel then packs its scalars by their dtypes
    (``set_scalar_arg_dtypes``: pyopencl's fast ``set_args``)."""
    key = k.int_ptr
    sig = _params.get(key)
    if sig is None:
        sig = tuple(_param(k, i) for i in range(k.num_args))
        k.set_scalar_arg_dtypes([None if p.pointer else p.dtype for p in sig])
        _params[key] = sig
    return sig


def run(queue: cl.CommandQueue, program, name: str, size, *args, local: tuple[int, ...] | None = None):
    """Launch kernel ``name`` of ``program`` over ``size`` work-items with ``args``.

    Parameters
    ----------
    queue : the command queue (its context builds the program, once)
    program : a source stem of ``cl/`` (``"cdf"``) or ``(stem, flags)`` (``("contrib", dv.flags)``)
    name : the kernel's name
    size : int or tuple of ints, the work-items along each axis (rounded up to whole work-groups
        by :func:`launch`, whose rule gives the default ``local``); nothing is launched when
        any is 0
    args : one per kernel parameter, in order.  A device array (``pyopencl.array.Array``,
        of the parameter's element type) or buffer passes through, None is a null pointer;
        a numpy array becomes a read-only device copy of the parameter's element type (only
        for ``const`` / ``__constant`` parameters: outputs are device arrays),
        alive until the launch is done; a Python or numpy scalar becomes the parameter's
        numpy type (integers must be integral and in range)
    local : the work-group size

    Returns the launch's event, or None when nothing was launched.
    """
    dims = (int(size),) if isinstance(size, (int, np.integer)) else tuple(int(s) for s in size)
    if not all(dims):
        return None
    stem, flags = (program, ()) if isinstance(program, str) else program
    ctx = queue.context
    k = kernel(ctx, stem, name, tuple(flags))
    sig = _signature(k)
    if len(args) != len(sig):
        raise TypeError(f"kernel {name} of cl/{stem}.cl takes {len(sig)} arguments ({', '.join(p.name for p in sig)}), "
                        f"not {len(args)}")
    uploads: list = []
    k.set_args(*[p.convert(ctx, name, a, uploads) for p, a in zip(sig, args)])
    event = launch(queue, k, dims, local)
    pending = getattr(_pending, "q", None)
    if pending is None:
        pending = _pending.q = deque()
    while pending and pending[0][0].command_execution_status == cl.command_execution_status.COMPLETE:
        pending.popleft()
    if uploads:
        pending.append((event, uploads))
    return event


def upload(queue: cl.CommandQueue, a, dtype=None) -> cla.Array:
    """A device copy of the host array ``a`` (flattened, C order; ``dtype`` if given), with at
    least one element (zeros for an empty ``a``)."""
    a = np.ascontiguousarray(a, dtype).reshape(-1)
    return cla.to_device(queue, a if a.size else np.zeros(1, a.dtype))


def device_args(queue: cl.CommandQueue, args) -> tuple:
    """``args`` for :func:`run` with every numpy array uploaded once (:func:`upload`, same
    dtype): the form of arguments that many launches share.  Scalars are kept."""
    return tuple(upload(queue, a) if isinstance(a, np.ndarray) else a for a in args)


def columns(a, dtype=np.float32) -> list[np.ndarray]:
    """The columns of an (n, k) array as k contiguous arrays: the structure-of-arrays form in
    which the kernels take positions, normals and colours."""
    a = np.asarray(a)
    return [np.ascontiguousarray(a[:, c], dtype) for c in range(a.shape[1])]

# }}}
