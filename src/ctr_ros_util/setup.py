"""ament_python package ctr_ros_util (colcon build, or pip install for the venv)."""

from setuptools import setup

PACKAGE_NAME = "ctr_ros_util"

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
    description="What the CTR node packages share: the node entry point's life cycle.",
    license="Apache-2.0",
)
