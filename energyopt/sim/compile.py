"""Compilation of casadi functions to C, and calling them: casadi's C for a function, built with the machine's C
compiler into a cached shared library (keyed by the generators' sources and the compiler flags, so a changed
generator rebuilds), loaded once per process; and the calls through preallocated buffers the hot loops use."""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from .._version import __version__
from ..caches import remember


def cache_dir() -> Path:
    """Where compiled steps are kept: $ENERGYOPT_CACHE_DIR or ~/.cache/energyopt."""
    root = os.environ.get("ENERGYOPT_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "energyopt")
    return Path(root)


_LOADED: dict[str, ca.Function] = {}


def casadi_source(fn: ca.Function) -> str:
    """casadi's C for ``fn``."""
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
        gen.add(fn)
        gen.generate(tmp + os.sep)
        return Path(tmp, f"{fn.name()}.c").read_text()


def _compile(fn: ca.Function) -> Path | None:
    """The shared library of ``fn`` in the cache, compiled if it is not there yet (keyed by a hash of
    its generated source); None when no compiler works."""
    return compile_source(fn.name(), casadi_source(fn), ["-O2"])


def compile_source(name: str, source: str, flags: list[str]) -> Path | None:
    """The shared library of the C ``source`` in the cache, compiled with ``flags`` (plus $ENERGYOPT_CFLAGS) if
    it is not there yet, keyed by a hash of source, flags and version; None when no compiler works."""
    extra = os.environ.get("ENERGYOPT_CFLAGS", "")
    flags = [*flags, *extra.split()]
    digest = hashlib.sha256((source + __version__ + " ".join(flags)).encode()).hexdigest()[:20]
    target = cache_dir() / f"{name}_{digest}.so"
    if not target.exists():
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
                c_file = Path(tmp, "fn.c")
                c_file.write_text(source)
                so_tmp = Path(tmp, "fn.so")
                compiler = os.environ.get("CC", "cc")
                subprocess.run([compiler, *flags, "-shared", "-fPIC", "-o", str(so_tmp), str(c_file), "-lm"],
                               check=True, capture_output=True, timeout=600)
                os.replace(so_tmp, target)   # atomic: parallel runs never load a half-written file
        except (OSError, subprocess.SubprocessError) as exc:
            warnings.warn(f"energyopt: cannot compile {name} ({exc}); using a slower path that gives the same "
                          "numbers", RuntimeWarning, stacklevel=3)
            return None
    return target


def _load(name: str, path: Path) -> ca.Function:
    key = str(path)
    if key not in _LOADED:
        remember(_LOADED, key, ca.external(name, key))
    return _LOADED[key]


def compiled(fn: ca.Function) -> ca.Function:
    """``fn`` as compiled C, cached on disk by a hash of its generated source.

    Falls back to casadi's virtual machine (same numbers, several times slower) when no C
    compiler is available or ENERGYOPT_NO_COMPILE is set.
    """
    if os.environ.get("ENERGYOPT_NO_COMPILE"):
        return fn
    target = _compile(fn)
    return fn if target is None else _load(fn.name(), target)


#: the modules whose code generates the closed-loop step: part of the key of a compiled step
_GENERATORS = ("sim/closed_loop.py", "model/losses.py", "model/bus.py", "model/symbolic_dynamics.py", "sim/lanes.py")
_GENERATOR_HASH: list[str] = []


def library_by_key(name: str, key: str, make_source, flags: list[str]) -> Path | None:
    """The shared library of ``make_source()`` compiled with ``flags`` (:func:`compile_source`), found without
    calling ``make_source`` when one was compiled before for the same ``key``: the caller's description of
    what determines the source (the model's fingerprint, cycles per step, supply types, integrator). The hash
    of the generating modules' source, casadi's and energyopt's versions and the flags are added here, so a
    change to any of them compiles anew. None when no compiler works."""
    if not _GENERATOR_HASH:
        here = Path(__file__).resolve().parent.parent          # the package
        _GENERATOR_HASH.append(hashlib.sha256(b"".join((here / f).read_bytes() for f in _GENERATORS)).hexdigest())
    text = "|".join((key, _GENERATOR_HASH[0], ca.__version__, __version__, " ".join(flags),
                     os.environ.get("ENERGYOPT_CFLAGS", "")))
    alias = cache_dir() / f"{name}_key_{hashlib.sha256(text.encode()).hexdigest()[:20]}.so"
    if alias.exists():
        return alias
    target = compile_source(name, make_source(), flags)
    if target is None:
        return None
    try:   # the key's name for the library just compiled (a hard link, placed atomically)
        tmp = alias.with_name(alias.name + f".{os.getpid()}.tmp")
        os.link(target, tmp)
        os.replace(tmp, alias)
    except OSError:
        pass                                  # no alias: the next process generates the source again
    return target


def compiled_by_key(name: str, key: str, build) -> ca.Function:
    """Like ``compiled(build())``, but a library compiled before for the same ``key`` is loaded without
    building the expression at all (for six axes that costs ~0.7 s a process); see :func:`library_by_key`."""
    if os.environ.get("ENERGYOPT_NO_COMPILE"):
        return build()
    built: list[ca.Function] = []

    def source() -> str:
        built.append(build())
        return casadi_source(built[0])
    target = library_by_key(name, key, source, ["-O2"])
    if target is None:
        return built[0] if built else build()
    return _load(name, target)


class BufferedCall:
    """A compiled function with its casadi buffer and numpy input/output arrays registered once: through
    SWIG, making a buffer and registering one array cost ~3-10 us each, many times a short chunk's work."""

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self.buffer, self.evaluate = fn.buffer()
        self.inputs = [np.empty(fn.size_in(k), order="F") for k in range(fn.n_in())]
        self.outputs = [np.empty(fn.size_out(k), order="F") for k in range(fn.n_out())]
        for k, arg in enumerate(self.inputs):
            self.buffer.set_arg(k, memoryview(arg.T))
        for k, res in enumerate(self.outputs):
            self.buffer.set_res(k, memoryview(res.T))
        self.held: list = [None] * fn.n_in()              # the constant inputs copied last, by identity

    def __call__(self, args: list[np.ndarray], constant_from: int | None = None) -> list[np.ndarray]:
        for k, (target, value) in enumerate(zip(self.inputs, args)):
            if constant_from is not None and k >= constant_from:
                if self.held[k] is value:
                    continue                              # the same constant array as last time: in place already
                self.held[k] = value
            value = np.asarray(value, dtype=float)
            if value.shape != target.shape:
                value = value.reshape(target.shape)       # (n,) for (n, 1) and the like; else an error
            target[...] = value
        self.evaluate()
        return self.outputs


_BUFFERED: dict[int, BufferedCall] = {}


def call_in_place(fn: ca.Function, args: list[np.ndarray], constant_from: int | None = None) -> list[np.ndarray]:
    """Evaluate ``fn`` on numpy arrays through casadi's function buffers, without casadi.DM copies.

    Converting to and from casadi.DM costs more than a compiled step itself. casadi reads and writes
    column-major memory; a Fortran-ordered array's transpose is the C-contiguous view of that memory,
    which is what the buffer interface accepts. The arrays returned are the function's own output
    buffers, valid until its next call: copy what you keep. ``constant_from``: the arguments from this index on
    are constants that the caller never changes in place (a new array for a new value): one that is the same
    object as in the previous call is not copied again.
    """
    call = _BUFFERED.get(id(fn))
    if call is None or call.fn is not fn:
        call = BufferedCall(fn)
        remember(_BUFFERED, id(fn), call)
    return call(args, constant_from)


