"""OpenCL plumbing: the context and queue, and programs built from ``cl/`` with feature flags.

This is the only module that knows where the kernel sources live.  Programs are built
once per (context, source stem, flags) and memoised; launchers fetch kernels through
:func:`kernel`, which also memoises the kernel object.

The compiler's output is the project's business, not the user's: a build's log (and what
the compiler writes to the process's stderr meanwhile) goes to the ``aic_cl.opencl``
logger at debug level and stays readable through :func:`build_log`; pyopencl's
``CompilerWarning`` is not raised.  Every kernel builds with an empty log on every x86
CPU (``tests/test_kernel_builds.py``).  A build that fails raises
:class:`aic_cl.errors.KernelBuildError` naming the file, the flags and the log.

By default the context is PoCL's CPU device (the ``Portable Computing Language``
platform).  ``PYOPENCL_CTX`` chooses another one, as in pyopencl.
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
from importlib import resources

import pyopencl as cl

from .errors import AicError, KernelBuildError

__all__ = ["cl_dir", "get_context", "get_queue", "build_program", "build_log", "kernel", "flags_from_features",
           "launch"]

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


@functools.lru_cache(maxsize=None)
def get_context() -> cl.Context:
    """The process-wide OpenCL context: PoCL's CPU device unless ``PYOPENCL_CTX`` says otherwise."""
    if os.environ.get("PYOPENCL_CTX"):
        return cl.create_some_context(interactive=False)
    try:
        platforms = cl.get_platforms()
    except cl.Error as exc:  # no ICD loader / no platform
        raise AicError(f"no OpenCL platform found ({exc}); install PoCL with `pip install pyopencl[pocl]`") from None
    for p in platforms:
        if _POCL in p.name and p.get_devices():
            return cl.Context(p.get_devices()[:1])
    for p in platforms:
        devs = p.get_devices(device_type=cl.device_type.CPU) or p.get_devices()
        if devs:
            return cl.Context(devs[:1])
    raise AicError("no OpenCL device found; install PoCL with `pip install pyopencl[pocl]`")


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
            options = ["-I", cl_dir(), *flags]
            with _stderr_captured() as chatter, warnings.catch_warnings():
                warnings.simplefilter("ignore", cl.CompilerWarning)
                failure = None
                try:
                    prg = cl.Program(ctx, src).build(options=options)
                except cl.Error as exc:  # raised below, without pyopencl's error as context (unpicklable)
                    failure = KernelBuildError(path, tuple(flags), f"{exc}\n{chatter()}".strip())
                printed = chatter()
            if failure is not None:
                raise failure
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
