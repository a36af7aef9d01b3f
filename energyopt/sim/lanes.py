"""Lane-parallel C for the closed-loop step: a block of scenarios advanced by one stream of vector instructions.

casadi's code generator writes scalar C, and its ``map`` over scenarios is a loop of scalar calls: batching saves
calls, not arithmetic. Here the step's two SX functions (the multibody terms and the controller cycle) are written
out again from casadi's own instruction list, one C statement per instruction on a vector of ``LANES`` doubles
(GCC/clang vector extensions), so one instruction advances a block of scenarios. casadi has no such output, which
is why this is hand-written.

Bit for bit the same numbers as casadi's compiled step: every instruction becomes the same IEEE operation in the
same order (no reassociation, no contraction into fused multiply-adds: ``-ffp-contract=off``); fmin/fmax keep
C99's NaN rule; comparisons, logic and if_else become masks and blends giving casadi's 1.0/0.0; the
transcendental functions (tanh, pow, sin, cos, ...) are libm's own scalar calls, lane by lane (libm has no vector
variant with the same results).

Inside a kernel, element ``j`` of an input or output (a matrix's elements column-major, as casadi numbers its
nonzeros) is the vector at ``[j * LANES]``: lane ``l`` is scenario ``l`` of the block. Inputs that are one for all
scenarios (the link membership, the controller cycle, the index of the cycle in the step) are given once. The run
(``energyopt_lanes_run``) gathers each block's inputs from, and scatters its results to, per-scenario arrays in
the layouts of the casadi step, so nothing is rearranged in Python.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import casadi as ca
import numpy as np

from ..caches import remember

#: scenarios per block of a batch: one 256-bit vector of doubles (AVX2 does it in one instruction, SSE2 in two).
#: A single run uses one lane: the same statements on scalars, about a third faster than casadi's own C (named
#: locals the compiler keeps in registers instead of its work array; benchmarks/sweep.py)
LANES = 4

# each operation on vectors of LANES doubles (GCC/clang vector extensions). A comparison gives a mask (all bits
# set where true), turned into casadi's 1.0/0.0 by keeping the bits of 1.0; selects are bitwise blends
_BINARY = {
    ca.OP_ADD: "({0}+{1})", ca.OP_SUB: "({0}-{1})", ca.OP_MUL: "({0}*{1})", ca.OP_DIV: "({0}/{1})",
    ca.OP_LT: "TRUTH({0}<{1})", ca.OP_LE: "TRUTH({0}<={1})", ca.OP_EQ: "TRUTH({0}=={1})",
    ca.OP_NE: "TRUTH({0}!={1})", ca.OP_AND: "TRUTH(({0}!=ZERO)&({1}!=ZERO))",
    ca.OP_OR: "TRUTH(({0}!=ZERO)|({1}!=ZERO))",
    ca.OP_IF_ELSE_ZERO: "KEEP({0}!=ZERO,{1})",
    # C99 fmin/fmax, what casadi's code calls: a NaN argument yields the other one
    ca.OP_FMIN: "SELECT(({0}<{1})|({1}!={1}),{0},{1})", ca.OP_FMAX: "SELECT(({0}>{1})|({1}!={1}),{0},{1})",
}
_UNARY = {
    ca.OP_NEG: "(-{0})", ca.OP_SQ: "({0}*{0})", ca.OP_TWICE: "(TWO*{0})", ca.OP_INV: "(ONE/{0})",
    ca.OP_NOT: "TRUTH({0}==ZERO)", ca.OP_FABS: "((V)((M){0}&ABS_BITS))", ca.OP_ASSIGN: "{0}",
    ca.OP_SIGN: "SELECT({0}<ZERO,-ONE,SELECT({0}>ZERO,ONE,{0}))",
}
#: libm calls, made lane by lane (libm has no vector variant with the same results); sqrt is exact either way
_CALLS = {
    ca.OP_SQRT: "sqrt", ca.OP_FLOOR: "floor", ca.OP_CEIL: "ceil", ca.OP_COPYSIGN: "copysign",
    ca.OP_TANH: "tanh", ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_TAN: "tan", ca.OP_EXP: "exp", ca.OP_LOG: "log",
    ca.OP_ASIN: "asin", ca.OP_ACOS: "acos", ca.OP_ATAN: "atan", ca.OP_SINH: "sinh", ca.OP_COSH: "cosh",
    ca.OP_ERF: "erf", ca.OP_EXPM1: "expm1", ca.OP_LOG1P: "log1p",
    ca.OP_POW: "pow", ca.OP_CONSTPOW: "pow", ca.OP_ATAN2: "atan2", ca.OP_FMOD: "fmod", ca.OP_HYPOT: "hypot",
}


def prelude(lanes: int) -> str:
    """The C types and macros of kernels on vectors of ``lanes`` doubles."""
    return f"""#include <math.h>
#include <string.h>
typedef double V __attribute__((vector_size({8 * lanes})));
typedef long long M __attribute__((vector_size({8 * lanes})));
typedef double VU __attribute__((vector_size({8 * lanes}), aligned(8)));   /* unaligned access */
#define BCAST(c) ((V){{{", ".join(["(c)"] * lanes)}}})
#define ZERO BCAST(0.0)
#define ONE BCAST(1.0)
#define TWO BCAST(2.0)
static const M ONE_BITS = {{{", ".join(["0x3ff0000000000000LL"] * lanes)}}};
static const M ABS_BITS = {{{", ".join(["0x7fffffffffffffffLL"] * lanes)}}};
#define TRUTH(mask) ((V)((M)(mask) & ONE_BITS))
#define KEEP(mask, x) ((V)((M)(mask) & (M)(x)))
#define SELECT(mask, x, y) ((V)(((M)(mask) & (M)(x)) | (~(M)(mask) & (M)(y))))
#define LOAD(p) ((V)*(const VU*)(p))
#define STORE(p, x) (*(VU*)(p) = (VU)(x))
"""


def _literal(value: float) -> str:
    if math.isnan(value):
        return "BCAST(NAN)"
    if math.isinf(value):
        return "BCAST(INFINITY)" if value > 0 else "BCAST(-INFINITY)"
    return f"BCAST({float(value).hex()})"        # exact


def kernel_source(fn: ca.Function, name: str, shared: frozenset[int] = frozenset(), lanes: int = LANES) -> str:
    """C of ``static void name(const double** arg, double** res)`` evaluating the SX function ``fn`` for one
    block of ``lanes`` scenarios: element ``j`` of an argument or result is the vector at ``[j * lanes]`` (inputs
    numbered in ``shared``: one value for all, at ``[j]``). casadi's instructions in their order, one vector
    statement each (its work slots renamed into single assignments)."""
    if not fn.is_a("SXFunction"):
        raise TypeError(f"{fn.name()}: only SX functions are written lane-parallel")
    slot: dict[int, str] = {}
    body: list[str] = []
    made: dict[str, tuple[int, tuple[str, ...]]] = {}     # value -> (operation, its arguments)

    def branch(v: str):
        """(condition, value, negated) of v = if_else_zero(condition, value), the condition unwrapped from a NOT."""
        op, args = made.get(v, (None, ()))
        if op != ca.OP_IF_ELSE_ZERO:
            return None
        inner = made.get(args[0], (None, ()))
        return (inner[1][0], args[1], True) if inner[0] == ca.OP_NOT else (args[0], args[1], False)
    for k in range(fn.n_instructions()):
        op, ins, outs = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_OUTPUT:
            body.append(f"STORE(r{outs[0]} + {outs[1] * lanes}, {slot[ins[0]]});")
            continue
        value = f"t{k}"
        if op == ca.OP_INPUT:
            source = f"a{ins[0]}"
            expr = (f"BCAST({source}[{ins[1]}])" if ins[0] in shared else f"LOAD({source} + {ins[1] * lanes})")
        elif op == ca.OP_CONST:
            expr = _literal(fn.instruction_constant(k))
        elif op in _BINARY or op in _UNARY:
            args = tuple(slot[a] for a in ins)
            made[value] = (op, args)
            expr = (_BINARY.get(op) or _UNARY[op]).format(*args)
            if op == ca.OP_ADD and (sides := [branch(a) for a in args]) and None not in sides:
                # casadi's if_else(c, a, b) is if_else_zero(c, a) + if_else_zero(!c, b): one blend instead. The
                # same bits: where c holds, a + 0 (the other term is +0); elsewhere 0 + b, and IEEE addition
                # commutes; so the blend is followed by + 0
                (c1, v1, n1), (c2, v2, n2) = sides
                if c1 == c2 and n1 != n2:
                    taken, other = (v1, v2) if not n1 else (v2, v1)
                    expr = f"(SELECT({c1}!=ZERO,{taken},{other})+ZERO)"
        elif op in _CALLS:
            args = [slot[a] for a in ins]
            calls = ", ".join(f"{_CALLS[op]}({', '.join(f'{a}[{i}]' for a in args)})" for i in range(lanes))
            expr = f"((V){{{calls}}})"
        else:
            raise NotImplementedError(f"{fn.name()}: casadi operation {op} has no lane-parallel form")
        body.append(f"const V {value} = {expr};")
        slot[outs[0]] = value
    lines = [f"static void {name}(const double** arg, double** res) {{"]
    lines += [f"  const double* a{i} = arg[{i}];" for i in range(fn.n_in())]
    lines += [f"  double* r{o} = res[{o}];" for o in range(fn.n_out())]
    lines += ["  " + text for text in body]
    lines.append("}")
    return "\n".join(lines) + "\n"


def _size(fn: ca.Function, k: int, output: bool = False) -> int:
    sp = fn.sparsity_out(k) if output else fn.sparsity_in(k)
    if not sp.is_dense():
        raise ValueError(f"{fn.name()}: {'output' if output else 'input'} {k} is sparse")
    return sp.nnz()


def step_runner_source(mechanics: ca.Function, cycle: ca.Function, substeps: int, lanes: int = LANES) -> str:
    """C of ``energyopt_lanes_run``: ``n_steps`` closed-loop steps (the mechanics, then ``substeps`` controller
    cycles, as closed_loop.StepBuilder.build chains them) of ``n_scenarios`` scenarios, ``lanes`` at a time.

    Per scenario (arrays of pointers, one per scenario) the inputs as the casadi step takes them: initial axis
    state (n, nstate) and link state (nb, nbstate), column-major; the parameter matrices, column-major. The
    reference per scenario and channel (``ref[k * channels + c]``): a row-major table of ``ref_rows`` controller
    cycles by ``ref_width`` (n, or 1 for one value for all axes), a run longer than its table holding the last
    row (what setup.reference_matrix makes of it for casadi's step). The link membership and the controller
    cycle h [s] are one for all. Per scenario the results after every step, row-major: axis states
    (n, n_steps * nstate), link states (nb, n_steps * nbstate), outputs (ny, n_steps) - the layouts simulate's
    run_steps returns."""
    (n, nstate), (nb, nbstate) = cycle.size_in(0), cycle.size_in(1)
    channels = cycle.size2_in(2)
    nx, nxb, nref, npm, npb = (_size(cycle, k) for k in range(5))
    nm = [_size(mechanics, k, True) for k in range(mechanics.n_out())]
    ny = _size(cycle, 2, True)
    mech_args = ", ".join(["x", "p", "&h"])
    cycle_args = ", ".join(["x", "xb", "r", "p", "pb", "A", "&h"] + [f"m{k}" for k in range(len(nm))] + ["&sd"])
    L = lanes
    body = f"""
#ifdef _WIN32
#define ENERGYOPT_EXPORT __declspec(dllexport)
#else
#define ENERGYOPT_EXPORT
#endif
ENERGYOPT_EXPORT int energyopt_lanes_block(void) {{ return {L}; }}
ENERGYOPT_EXPORT int energyopt_lanes_outputs(void) {{ return {ny}; }}
ENERGYOPT_EXPORT int energyopt_lanes_run(const double* const* x0, const double* const* xb0, const double* const* ref,
                        const long* ref_rows, const long* ref_width,
                        const double* const* pm, const double* const* pbm, const double* A, double h, long n_steps,
                        long n_scenarios, double* const* x_out, double* const* xb_out, double* const* y_out) {{
  for (long first = 0; first < n_scenarios; first += {L}) {{
    double x[{nx * L}], xb[{nxb * L}], xn[{nx * L}], xbn[{nxb * L}], y[{ny * L}], r[{nref * L}];
    double p[{npm * L}], pb[{npb * L}];
    {" ".join(f"double m{k}[{size * L}];" for k, size in enumerate(nm))}
    long k[{L}];
    int valid[{L}];
    for (int l = 0; l < {L}; ++l) {{     /* a block's spare lanes repeat its first scenario, unwritten */
      valid[l] = first + l < n_scenarios;
      k[l] = valid[l] ? first + l : first;
      for (int j = 0; j < {nx}; ++j) x[j * {L} + l] = x0[k[l]][j];
      for (int j = 0; j < {nxb}; ++j) xb[j * {L} + l] = xb0[k[l]][j];
      for (int j = 0; j < {npm}; ++j) p[j * {L} + l] = pm[k[l]][j];
      for (int j = 0; j < {npb}; ++j) pb[j * {L} + l] = pbm[k[l]][j];
    }}
    for (long t = 0; t < n_steps; ++t) {{
      const double* margs[3] = {{{mech_args}}};
      double* mres[{len(nm)}] = {{{", ".join(f"m{k}" for k in range(len(nm)))}}};
      energyopt_lanes_mechanics(margs, mres);
      for (int s = 0; s < {substeps}; ++s) {{
        const double sd = (double)s;
        const long m = t * {substeps} + s;                      /* this controller cycle */
        for (int l = 0; l < {L}; ++l)
          for (int c = 0; c < {channels}; ++c) {{
            const long table = k[l] * {channels} + c;
            const long row = m < ref_rows[table] ? m : ref_rows[table] - 1;
            for (int i = 0; i < {n}; ++i)
              r[(i + {n} * c) * {L} + l] = ref[table][row * ref_width[table] + (ref_width[table] == 1 ? 0 : i)];
          }}
        const double* cargs[{cycle.n_in()}] = {{{cycle_args}}};
        double* cres[3] = {{xn, xbn, y}};
        energyopt_lanes_cycle(cargs, cres);
        memcpy(x, xn, sizeof x);
        memcpy(xb, xbn, sizeof xb);
      }}
      for (int l = 0; l < {L}; ++l) {{
        if (!valid[l]) continue;
        for (int c = 0; c < {nstate}; ++c)
          for (int i = 0; i < {n}; ++i)
            x_out[k[l]][(i * n_steps + t) * {nstate} + c] = x[(i + {n} * c) * {L} + l];
        for (int c = 0; c < {nbstate}; ++c)
          for (int i = 0; i < {nb}; ++i)
            xb_out[k[l]][(i * n_steps + t) * {nbstate} + c] = xb[(i + {nb} * c) * {L} + l];
        for (int j = 0; j < {ny}; ++j)
          y_out[k[l]][j * n_steps + t] = y[j * {L} + l];
      }}
    }}
  }}
  return 0;
}}
"""
    # shared inputs: of the mechanics the cycle h; of the controller cycle the membership, h and the cycle's index
    return (prelude(lanes) + kernel_source(mechanics, "energyopt_lanes_mechanics", frozenset({2}), lanes)
            + kernel_source(cycle, "energyopt_lanes_cycle", frozenset({5, 6, 12}), lanes) + body)


def step_kernels_source(make_dynamics, substeps: int, supply_types: tuple[str, ...], integrator: str,
                        lanes: int = 1) -> tuple[str, list[int]]:
    """C of the closed-loop step's two kernels on vectors of ``lanes`` doubles (the prelude,
    ``energyopt_lanes_mechanics`` and ``energyopt_lanes_cycle``, as step_runner_source writes them), for a
    caller with a loop of its own (energyopt.fmu): the source and the sizes of the mechanics' outputs (the
    cycle's inputs after h, before the cycle's index)."""
    from .closed_loop import StepBuilder
    builder = StepBuilder(make_dynamics(), substeps, supply_types, integrator)
    mechanics, cycle = builder._mechanics(), builder._cycle()
    return (prelude(lanes) + kernel_source(mechanics, "energyopt_lanes_mechanics", frozenset({2}), lanes)
            + kernel_source(cycle, "energyopt_lanes_cycle", frozenset({5, 6, 12}), lanes),
            [_size(mechanics, k, True) for k in range(mechanics.n_out())])


def compiler_flags() -> list[str]:
    """Flags of the lane-parallel library: the same IEEE operations as the scalar step (no contraction into
    fused multiply-adds), sqrt inlined (no errno to set; no value changes); AVX2 where the processor has it
    (-O3 measured the same as -O2 here)."""
    flags = ["-O2", "-ffp-contract=off", "-fno-math-errno"]
    if _cpu_has("avx2"):
        flags.append("-mavx2")
    return flags


def _cpu_has(feature: str) -> bool:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return feature in line.split()
    except OSError:
        pass
    return False


class LaneRunner:
    """The compiled lane-parallel run (a shared library called through ctypes)."""

    def __init__(self, library: Path):
        self.library = ctypes.CDLL(str(library))
        self.lanes = self.library.energyopt_lanes_block()
        self.outputs = self.library.energyopt_lanes_outputs()
        run = self.library.energyopt_lanes_run
        pointers = ctypes.POINTER(ctypes.POINTER(ctypes.c_double))
        longs = ctypes.POINTER(ctypes.c_long)
        run.argtypes = [pointers] * 3 + [longs, longs] + [pointers] * 2 + [
            ctypes.POINTER(ctypes.c_double), ctypes.c_double, ctypes.c_long, ctypes.c_long] + [pointers] * 3
        run.restype = ctypes.c_int
        self._run = run

    def simulate(self, x0: list[np.ndarray], xb0: list[np.ndarray], ref: list[list[np.ndarray]],
                 pm: list[np.ndarray], pbm: list[np.ndarray], membership: np.ndarray, h: float, n_steps: int):
        """``n_steps`` steps of S scenarios, each given by its matrices as the casadi step takes them (initial
        axis and link states, parameter matrices) and its reference channels (per channel a (cycles, n) or
        (cycles,) array at the controller cycle, the last row held; the membership and the controller cycle ``h``
        [s] shared). Returns per scenario the axis states (n, n_steps * nstate), the link states
        (nb, n_steps * nbstate) and the outputs (ny, n_steps) after every step, as run_steps does."""
        S = len(x0)
        keep = []                                                # the arrays the pointers point into

        def table(arrays, order):
            arrays = [np.require(a, dtype=float, requirements=[order]) for a in arrays]
            keep.extend(arrays)
            return (ctypes.POINTER(ctypes.c_double) * len(arrays))(
                *[a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) for a in arrays])
        channels = [np.asarray(c, dtype=float) for scenario in ref for c in scenario]
        rows = (ctypes.c_long * len(channels))(*[len(c) for c in channels])
        widths = (ctypes.c_long * len(channels))(*[1 if c.ndim == 1 else c.shape[1] for c in channels])
        n, nstate = x0[0].shape
        nb, nbstate = xb0[0].shape
        x_out = [np.empty((n, n_steps * nstate)) for _ in range(S)]
        xb_out = [np.empty((nb, n_steps * nbstate)) for _ in range(S)]
        y_out = [np.empty((self.outputs, n_steps)) for _ in range(S)]
        shared = np.require(membership, dtype=float, requirements=["F"])
        self._run(table(x0, "F"), table(xb0, "F"), table(channels, "C"), rows, widths, table(pm, "F"), table(pbm, "F"),
                  shared.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), float(h), int(n_steps), S,
                  table(x_out, "C"), table(xb_out, "C"), table(y_out, "C"))
        return x_out, xb_out, y_out


_RUNNERS: dict[tuple[str, int], LaneRunner] = {}


def compiled_runner(make_dynamics, substeps: int, supply_types: tuple[str, ...], integrator: str, key: str,
                    lanes: int = LANES) -> LaneRunner | None:
    """The lane-parallel run of the closed-loop step (closed_loop.StepBuilder's mechanics and controller cycle)
    on blocks of ``lanes`` scenarios, compiled once per ``key`` (closed_loop.library_by_key); None without a
    working C compiler. ``make_dynamics()`` gives the symbolic dynamics, called only when the source is
    generated."""
    import os

    from .closed_loop import StepBuilder
    from .compile import library_by_key
    if os.environ.get("ENERGYOPT_NO_COMPILE"):
        return None
    if (key, lanes) not in _RUNNERS:
        def source() -> str:
            builder = StepBuilder(make_dynamics(), substeps, supply_types, integrator)
            return step_runner_source(builder._mechanics(), builder._cycle(), substeps, lanes)
        try:
            library = library_by_key(f"energyopt_lanes{lanes}", key, source, compiler_flags())
        except NotImplementedError:          # an operation kernel_source has no form for: the casadi map serves
            return None
        if library is None:
            return None
        remember(_RUNNERS, (key, lanes), LaneRunner(library))
    return _RUNNERS[key, lanes]


class KernelFunction:
    """An SX function evaluated by its lane-parallel kernel alone (:func:`kernel_source`), for checking the
    kernel against casadi: ``f(*inputs)`` with each input an (S, nnz) array of S scenarios (a shared input one
    row), returns the outputs as (S, nnz) arrays."""

    def __init__(self, fn: ca.Function, shared: frozenset[int] = frozenset(), lanes: int = LANES):
        from .compile import compile_source
        self.fn, self.shared, self.lanes = fn, shared, lanes
        source = (prelude(lanes) + kernel_source(fn, "kernel", shared, lanes) +
                  "void energyopt_kernel(const double** arg, double** res) { kernel(arg, res); }\n")
        library = compile_source(f"energyopt_kernel_{fn.name()}", source, compiler_flags())
        if library is None:
            raise RuntimeError("no working C compiler")
        self._call = ctypes.CDLL(str(library)).energyopt_kernel

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        S = max(np.atleast_2d(a).shape[0] for k, a in enumerate(inputs) if k not in self.shared)
        L = self.lanes
        blocks = -(-S // L)
        args = []
        for k, a in enumerate(inputs):
            a = np.atleast_2d(np.asarray(a, dtype=float))
            if k in self.shared:
                args.append(np.ascontiguousarray(a[0]))
            else:
                padded = np.concatenate([a, np.repeat(a[:1], blocks * L - S, axis=0)])
                args.append(np.ascontiguousarray(padded.reshape(blocks, L, -1).transpose(0, 2, 1)))
        outs = [np.empty((blocks, self.fn.nnz_out(k), L)) for k in range(self.fn.n_out())]
        pointer = ctypes.POINTER(ctypes.c_double)
        for b in range(blocks):      # each block's views are contiguous: the kernel writes into them
            arg = (pointer * len(args))(*[(a if k in self.shared else a[b]).ctypes.data_as(pointer)
                                          for k, a in enumerate(args)])
            res = (pointer * len(outs))(*[o[b].ctypes.data_as(pointer) for o in outs])
            self._call(arg, res)
        return [o.transpose(0, 2, 1).reshape(blocks * L, -1)[:S] for o in outs]
