"""colcon / ament_python entry: the metadata lives in pyproject.toml.

Only what ament needs on top of a plain Python package is added here: the ament index
marker and package.xml under share/, which colcon installs and ``pip install`` ignores.
"""

from setuptools import setup

PACKAGE_NAME = "ctr_core"

setup(
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
    ],
)
