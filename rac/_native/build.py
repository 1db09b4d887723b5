"""Build rac's optional native controller step: ``python -m rac._native.build``.

Compiles ``_core.cpp`` (and nanobind's support library) into an extension module next
to this file. Needs a C++17 compiler and the ``native`` extra
(``pip install -e ".[native]"``: nanobind and the Eigen headers of ``cmeel-eigen``);
Pinocchio's headers come with the ``pin`` wheel (under ``site-packages/cmeel.prefix``)
and are used header-only, so nothing links to Pinocchio's libraries; NumPy's C API
headers come with ``numpy``. Without the extension rac runs its pure-Python path.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
# what Pinocchio's CMake config adds to its users' compile definitions (boost::variant of 25 joints)
DEFINES = ["BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30", "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
           "BOOST_FUSION_INVOKE_MAX_ARITY=12", "NDEBUG"]


class BuildError(RuntimeError):
    """The native extension could not be built (the message says what is missing)."""


def _prefix() -> Path:
    """site-packages/cmeel.prefix, where the pin and cmeel-eigen wheels put their headers."""
    import pinocchio

    for parent in Path(pinocchio.__file__).resolve().parents:
        cand = parent / "cmeel.prefix" / "include"
        if (cand / "pinocchio").is_dir():
            return cand
    raise BuildError("Pinocchio's headers (site-packages/cmeel.prefix/include/pinocchio) were not found: "
                     "install the 'pin' wheel")


def include_dirs() -> list[str]:
    try:
        import nanobind
    except ImportError:
        raise BuildError("nanobind is not installed: pip install -e \".[native]\"") from None
    inc = _prefix()
    eigen = inc / "eigen3"
    if not (eigen / "Eigen" / "Core").is_file():
        raise BuildError(f"Eigen headers not found in {eigen}: pip install -e \".[native]\" (cmeel-eigen)")
    import numpy  # the step reads its vectors through NumPy's C API (numpy/arrayobject.h)

    nb = Path(nanobind.include_dir()).parent
    return [nanobind.include_dir(), str(nb / "ext" / "robin_map" / "include"), sysconfig.get_paths()["include"],
            numpy.get_include(), str(inc), str(eigen)]


def build(cxx: str | None = None, opt: str = "-O3", verbose: bool = True) -> Path:
    """Compile the extension in place; returns its path. Raises BuildError."""
    import nanobind

    cxx = cxx or os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++") or shutil.which("clang++")
    if not cxx:
        raise BuildError("no C++ compiler found (set CXX)")
    incs = [f"-I{d}" for d in include_dirs()]
    from . import source_hash

    defs = [f"-D{d}" for d in DEFINES] + [f'-DRAC_SOURCE_HASH="{source_hash()}"']  # checked at import
    flags = ["-std=c++17", *opt.split(), "-fPIC", "-fvisibility=hidden", "-fno-strict-aliasing", "-w"]
    out = HERE / ("_core" + sysconfig.get_config_var("EXT_SUFFIX"))
    nb_src = Path(nanobind.source_dir()) / "nb_combined.cpp"
    with tempfile.TemporaryDirectory() as tmp:
        objs, procs = [], []
        for src in (HERE / "_core.cpp", nb_src):  # two compilations in parallel
            obj = Path(tmp) / (src.stem + ".o")
            cmd = [cxx, *flags, *defs, *incs, "-c", str(src), "-o", str(obj)]
            if verbose:
                print(" ".join(cmd), flush=True)
            procs.append((src, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)))
            objs.append(str(obj))
        for src, proc in procs:
            log, _ = proc.communicate()
            if proc.returncode:
                raise BuildError(f"compiling {src.name} failed:\n{log[-4000:]}")
        tmp_out = Path(tmp) / out.name
        cmd = [cxx, "-shared", *objs, "-o", str(tmp_out)]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode:
            raise BuildError(f"linking failed:\n{res.stdout[-2000:]}{res.stderr[-2000:]}")
        shutil.move(str(tmp_out), out)
    if verbose:
        print(f"built {out}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rac._native.build", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cxx", help="C++ compiler (default: $CXX, c++, g++ or clang++)")
    ap.add_argument("--opt", default="-O3",
                    help="optimisation flags (default -O3: the implicit update's regressor runs 1.5x faster than "
                         "with -O2, the explicit step the same; -march=native measured no faster)")
    a = ap.parse_args(argv)
    try:
        build(a.cxx, a.opt)
    except BuildError as exc:
        print(f"rac native build: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
