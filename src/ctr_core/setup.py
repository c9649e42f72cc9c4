"""Packaging of ctr_core, for pip (the venv's editable install) and colcon (ament_python).

colcon also installs what ament needs on top of a plain Python package: the ament index
marker, package.xml and the shipped policies under ``share/ctr_core``, which ``pip install``
ignores (there the policies come as package data). After a colcon install, the model's numba
kernels are compiled into the installed copy's cache, so that the first node to start does not
spend a minute compiling them (a cache the source tree has is copied, and only loaded).
"""

import os
import shutil
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.install import install

PACKAGE_NAME = "ctr_core"
POLICY_FILES = ("actor.safetensors", "policy.json")


def policy_data_files() -> list[tuple[str, list[str]]]:
    """``share/ctr_core/policies/<name>/`` for every shipped policy folder."""
    folders = sorted(os.path.dirname(path)
                     for path in glob(f"{PACKAGE_NAME}/policies/*/policy.json"))
    return [(f"share/{PACKAGE_NAME}/policies/{os.path.basename(folder)}",
             [os.path.join(folder, name) for name in POLICY_FILES]) for folder in folders]


class InstallAndCompileKernels(install):
    """``setup.py install`` (what colcon runs), then ``python -m ctr_core.kernels`` on the
    installed copy: numba caches compiled kernels beside their source, per install tree.

    A cache the source tree already has (``make setup`` compiles one) is copied first. The
    installed sources keep their modification times, which is what numba checks a cache
    against, so the installed copy loads it instead of compiling for a minute; a cache of
    other sources is ignored by numba and compiled anew.
    """

    def run(self) -> None:
        super().run()
        source_cache = os.path.join(PACKAGE_NAME, "__pycache__")
        installed_cache = os.path.join(self.install_lib, PACKAGE_NAME, "__pycache__")
        cached = sorted(glob(os.path.join(source_cache, "*.nb[ic]")))
        if cached:
            os.makedirs(installed_cache, exist_ok=True)
            for path in cached:
                shutil.copy2(path, installed_cache)
        # From the install folder: `-m` puts the working directory first on sys.path, and
        # colcon runs this from the source folder, whose copy must not be the one compiled.
        compiled = subprocess.run([sys.executable, "-m", f"{PACKAGE_NAME}.kernels"],
                                  cwd=self.install_lib, check=False)
        if compiled.returncode:
            print(f"warning: compiling {PACKAGE_NAME}'s kernels failed (status "
                  f"{compiled.returncode}); the first node start will compile them",
                  file=sys.stderr)


setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    description="Kinematics of concentric tube robots: robot descriptions, a fast "
                "forward-kinematics solver, the learning env and the policy runtime",
    license="Apache-2.0",
    maintainer="CTR project",
    maintainer_email="ctr@example.com",
    packages=find_packages(include=[PACKAGE_NAME, f"{PACKAGE_NAME}.*"]),
    package_data={PACKAGE_NAME: ["robots/*.yaml", "policies/*/*"]},
    # Ranges, not pins: the exact versions of a working set live in the repo's
    # requirements.txt. No python_requires: colcon-python-setup-py cannot parse the
    # SpecifierSet it becomes. gymnasium is for the learning env only (ctr_core.env).
    install_requires=["numpy", "scipy", "numba", "pyyaml", "safetensors"],
    extras_require={"learning": ["gymnasium", "stable-baselines3", "torch"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
        *policy_data_files(),
    ],
    cmdclass={"install": InstallAndCompileKernels},
    zip_safe=False,
)
