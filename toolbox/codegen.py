"""CasADi functions compiled to C with the system's compiler, cached on disk.

CasADi's virtual machine evaluates a small SX function in about a microsecond per call plus
its instructions; the same function generated as C (:class:`casadi.CodeGenerator`) and
compiled with ``-O2`` runs several times faster, which matters where one tick rolls out
thousands of RK4 steps (the sampled DWA of :mod:`toolbox.avoidance.dwa_classic`). The shared
library is cached under a name keyed by a hash of the generated C, the compiler and its
flags, so a function is compiled once per machine (a few tenths of a second) and loaded with
:func:`casadi.external` afterwards. Without a C compiler :func:`compile_function` returns
None and callers keep the VM function: both give the same numbers to round-off.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

from toolbox.cache import cached
from toolbox.files import replacing

__all__ = ["CEntry", "c_entry", "cache_dir", "compile_function", "find_compiler"]

#: Flags of every compilation. ``-O2`` measured fastest on the rollouts (``-O3`` and
#: ``-march=native`` were no faster); no ``-ffast-math``, so the C code rounds as the VM does.
FLAGS = ("-O2", "-fPIC", "-shared")


def find_compiler() -> str | None:
    """Path of a C compiler: ``$CC`` if set, else ``gcc`` or ``cc`` on the PATH, else None.

    Returns
    -------
    str or None
        The absolute path :func:`shutil.which` finds for the first of ``$CC``, ``gcc`` and
        ``cc`` that resolves; None when none does.

    Examples
    --------
    >>> find_compiler() is None or Path(find_compiler()).name != ""
    True
    """
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and (found := shutil.which(name)):
            return found
    return None


def cache_dir() -> Path:
    """Folder of the compiled libraries: ``$XDG_CACHE_HOME/arbiter-toolbox`` or ``~/.cache/...``.

    Returns
    -------
    pathlib.Path
        The folder; not created here (:func:`compile_function` creates it).

    Examples
    --------
    >>> cache_dir().name
    'arbiter-toolbox'
    """
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "arbiter-toolbox"


def compile_function(
    function: ca.Function, *, folder: Path | None = None, compiler: str | None = None
) -> ca.Function | None:
    """``function`` generated as C, compiled to a shared library and loaded, or None.

    Parameters
    ----------
    function : casadi.Function
        Any function CasADi can generate code for (SX functions, their maps).
    folder : pathlib.Path, optional
        Where the libraries are cached; :func:`cache_dir` when omitted (a temporary folder
        when that cannot be created).
    compiler : str, optional
        The C compiler; :func:`find_compiler` when omitted.

    Returns
    -------
    casadi.Function or None
        The compiled function, with the same inputs and outputs; None when no compiler is
        found.

    Raises
    ------
    RuntimeError
        When the compiler is found but fails.

    Examples
    --------
    >>> x = ca.SX.sym("x")
    >>> square = ca.Function("square", [x], [x**2])
    >>> fast = compile_function(square)
    >>> float((fast or square)(3.0))
    9.0
    """
    library = _library(function, folder, compiler)
    if library is None:
        return None
    # The library's path holds the digest of its source, compiler and flags: the key of
    # what it is built from.
    return cached(("library", str(library)), lambda: ca.external(function.name(), str(library)))


def _library(function: ca.Function, folder: Path | None, compiler: str | None) -> Path | None:
    """The shared library of ``function``, compiled on first use; None without a compiler."""
    cc = compiler or find_compiler()
    if cc is None:
        return None
    generator = ca.CodeGenerator(f"{function.name()}.c")
    generator.add(function)
    source = generator.dump()
    key = "\0".join((source, cc, *FLAGS, ca.CasadiMeta.version(), sys.platform))
    digest = hashlib.sha256(key.encode()).hexdigest()[:20]
    where = folder or cache_dir()
    try:
        where.mkdir(parents=True, exist_ok=True)
    except OSError:
        where = Path(tempfile.gettempdir()) / "arbiter-toolbox"
        where.mkdir(parents=True, exist_ok=True)
    library = where / f"{function.name()}_{digest}.so"
    if not library.exists():
        # Compiled into a private temporary name and renamed into place, so that
        # processes compiling the same function at once never load a half-written one.
        with (
            tempfile.TemporaryDirectory(dir=where) as tmp,
            replacing(library, mode=0o777) as built,
        ):
            c_file = Path(tmp) / f"{function.name()}.c"
            c_file.write_text(source)
            run = subprocess.run(
                [cc, *FLAGS, str(c_file), "-o", str(built), "-lm"],
                capture_output=True,
                text=True,
                check=False,
            )
            if run.returncode != 0:
                raise RuntimeError(
                    f"compile_function: {cc} failed on {function.name()}: {run.stderr.strip()}"
                )
    return library


#: The C signature of every function CasADi generates:
#: ``int f(const double** arg, double** res, casadi_int* iw, double* w, int mem)``.
_SIGNATURE = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int
)


@dataclass(frozen=True)
class CEntry:
    """A compiled CasADi function's C entry point, for a compiled kernel to call.

    Attributes
    ----------
    function : ctypes function
        ``int f(const double** arg, double** res, casadi_int* iw, double* w, int mem)``.
    address : int
        Its address, for a compiled kernel to call (``toolbox.kernels._call_c``): an
        integer argument costs the kernel's dispatch nothing, a ctypes function object a
        tenth of a millisecond per call.
    sz_arg, sz_res, sz_iw, sz_w : int
        Lengths of the pointer arrays ``arg`` and ``res`` and of the work arrays ``iw`` and
        ``w`` that a call needs (CasADi's ``sz_arg()`` ...; the pointer arrays are longer
        than the number of inputs and outputs where the function calls others).
    library : ctypes.CDLL
        The loaded library, kept alive with the entry point.
    """

    function: Any
    address: int
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int
    library: Any


def c_entry(function: ca.Function) -> CEntry | None:
    """The C entry point of ``function`` compiled as :func:`compile_function` compiles it.

    For compiled kernels that evaluate a CasADi function inside their own loops (one call per
    element, no Python in between): the same library, so the same numbers as the
    :func:`casadi.external` that :func:`compile_function` returns. The function's inputs and
    outputs are dense column vectors read and written in place.

    Parameters
    ----------
    function : casadi.Function
        An SX function; its work arrays must be empty or be passed by the caller.

    Returns
    -------
    CEntry or None
        None when no C compiler is found.

    Examples
    --------
    >>> x = ca.SX.sym("x")
    >>> entry = c_entry(ca.Function("cube", [x], [x**3]))
    >>> entry is None or entry.sz_arg >= 1
    True
    """
    library = _library(function, None, None)
    if library is None:
        return None

    def load() -> CEntry:
        handle = ctypes.CDLL(str(library))
        entry = _SIGNATURE((function.name(), handle))
        return CEntry(
            entry,
            int(ctypes.cast(entry, ctypes.c_void_p).value or 0),
            int(function.sz_arg()),
            int(function.sz_res()),
            int(function.sz_iw()),
            int(function.sz_w()),
            handle,
        )

    return cached(("c_entry", str(library)), load)
