"""ament_python package ctr_sim_node (colcon build, or pip install for the venv)."""

from setuptools import setup

PACKAGE_NAME = "ctr_sim_node"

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
    description="Simulated concentric tube robot: joint deltas in; joints, tip, backbone out.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ctr_sim_node = ctr_sim_node.sim_node:main",
        ],
    },
)
