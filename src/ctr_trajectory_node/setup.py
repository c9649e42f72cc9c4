"""ament_python package ctr_trajectory_node (colcon build, or pip install for the venv)."""

from setuptools import setup

PACKAGE_NAME = "ctr_trajectory_node"

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=[PACKAGE_NAME],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="CTR project",
    maintainer_email="ctr@example.com",
    description="Streams line, circle or waypoint goals for the tip of a concentric tube robot.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ctr_trajectory_node = ctr_trajectory_node.trajectory_node:main",
        ],
    },
)
