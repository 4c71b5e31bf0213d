"""Builds the extension module lrft through lrft's own CMake project (see pyproject.toml).

The module target lrft_python is configured for the interpreter running this build (so a
venv's Python gets a module of its ABI), built in Release without lrft's tests, examples and
benchmarks, and copied into the package as lrft/lrft.<abi>.so, which lrft/__init__.py imports.

Environment:
  LRFT_CMAKE_BUILD_DIR  the CMake build folder (kept between installs; default: setuptools' temp)
  LRFT_CMAKE_ARGS       more CMake arguments, after the defaults, so they win (shell words; e.g.
                        "-DLRFT_NATIVE=ON" for this machine's instruction set, or another build type)
"""

import os
import pathlib
import re
import shlex
import shutil
import subprocess
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = pathlib.Path(__file__).resolve().parent


def version():
    text = (ROOT / "include" / "lrft" / "core" / "version.hpp").read_text()
    return re.search(r'kVersion = "([^"]+)"', text).group(1)


class CMakeExtension(Extension):
    """An extension whose sources CMake knows."""

    def __init__(self, name):
        super().__init__(name, sources=[])


class CMakeBuild(build_ext):
    """Configures and builds the lrft_python target, then copies the module where setuptools wants it."""

    def build_extension(self, ext):
        target = pathlib.Path(self.get_ext_fullpath(ext.name)).resolve()
        build = pathlib.Path(os.environ.get("LRFT_CMAKE_BUILD_DIR") or pathlib.Path(self.build_temp) / "cmake").resolve()
        build.mkdir(parents=True, exist_ok=True)
        configure = [
            "cmake", "-S", str(ROOT), "-B", str(build),
            "-DCMAKE_BUILD_TYPE=Release",
            f"-DLRFT_PYTHON={sys.executable}",
            f"-DPython_EXECUTABLE={sys.executable}",
            "-DLRFT_BUILD_PYTHON=ON", "-DLRFT_BUILD_TESTS=OFF", "-DLRFT_BUILD_EXAMPLES=OFF",
            "-DLRFT_BUILD_BENCHMARKS=OFF", "-DLRFT_INSTALL=OFF",
        ] + shlex.split(os.environ.get("LRFT_CMAKE_ARGS", ""))
        subprocess.run(configure, check=True, stdout=subprocess.DEVNULL)
        jobs = os.environ.get("CMAKE_BUILD_PARALLEL_LEVEL") or str(os.cpu_count() or 1)
        subprocess.run(["cmake", "--build", str(build), "--target", "lrft_python", "--parallel", jobs], check=True)
        suffix = target.name[len("lrft"):]
        built = build / "python" / ("lrft" + suffix)
        if not built.exists():
            raise RuntimeError(f"lrft: CMake built no {built.name} in {built.parent}")
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(built, target)


setup(
    version=version(),
    ext_modules=[CMakeExtension("lrft.lrft")],
    cmdclass={"build_ext": CMakeBuild},
    zip_safe=False,
)
