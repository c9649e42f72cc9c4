"""Point the ROS wheels' hard-coded Python and NumPy include dirs at this interpreter's.

The ``ros-jazzy-*`` wheels ship CMake export files (``*__rosidl_generator_pyExport.cmake``)
that name the include dirs of the machine the wheels were built on, for example
``/opt/python/cp311-cp311/include/python3.11`` and that interpreter's NumPy include dir.
CMake refuses to import a target whose include dirs do not exist, so building any rosidl
interface package against the wheels fails until those paths are rewritten.

Run this with the virtual environment's python. It rewrites every Python include dir
(``.../include/python3.X``) and NumPy include dir (``.../numpy/_core/include`` or
``.../numpy/core/include``) in those files to the ones of the running interpreter. Running it
again changes nothing, and it also repairs files after the venv was moved.
"""

from __future__ import annotations

import argparse
import re
import sys
import sysconfig
from pathlib import Path

import numpy

EXPORT_GLOB = "share/*/cmake/*__rosidl_generator_pyExport*.cmake"
# A path element never contains ';' (CMake list separator) or '"' (string delimiter).
PYTHON_INCLUDE_RE = re.compile(r'[^;"\s]*/include/python3\.\d+[a-z]*(?=[;"])')
NUMPY_INCLUDE_RE = re.compile(r'[^;"\s]*/numpy/(?:_core|core)/include(?=[;"])')


def fix_file(path: Path, python_include: str, numpy_include: str) -> bool:
    """Rewrite the include dirs in one export file.

    :param path: the CMake export file
    :param python_include: directory that holds ``Python.h``
    :param numpy_include: NumPy's C include directory
    :return: True when the file was changed
    """
    text = path.read_text()
    fixed = PYTHON_INCLUDE_RE.sub(python_include, text)
    fixed = NUMPY_INCLUDE_RE.sub(numpy_include, fixed)
    if fixed == text:
        return False
    path.write_text(fixed)
    return True


def main(argv: list[str] | None = None) -> int:
    """Fix all export files under a prefix.

    :param argv: command-line arguments (default: ``sys.argv[1:]``)
    :return: process exit status
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--prefix", type=Path, default=Path(sys.prefix),
        help="ament prefix that holds share/<pkg>/cmake (default: this python's sys.prefix)")
    args = parser.parse_args(argv)

    python_include = sysconfig.get_paths()["include"]
    numpy_include = numpy.get_include()
    if not (Path(python_include) / "Python.h").is_file():
        print(f"error: {python_include}/Python.h is missing; install the Python headers "
              f"(Debian: apt-get install python3-dev)", file=sys.stderr)
        return 1

    files = sorted(args.prefix.glob(EXPORT_GLOB))
    if not files:
        print(f"error: no {EXPORT_GLOB} under {args.prefix}; are the ROS wheels installed?",
              file=sys.stderr)
        return 1
    changed = sum(fix_file(path, python_include, numpy_include) for path in files)
    print(f"fix_rosidl_paths: {changed} of {len(files)} export files rewritten "
          f"(python include {python_include}, numpy include {numpy_include})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
