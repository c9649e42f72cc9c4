"""ament_python package ctr_bringup (colcon build, or pip install for the venv)."""

from glob import glob

from setuptools import setup

PACKAGE_NAME = "ctr_bringup"

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=[PACKAGE_NAME],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
        (f"share/{PACKAGE_NAME}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE_NAME}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE_NAME}/rviz", glob("rviz/*.rviz")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="CTR project",
    maintainer_email="ctr@example.com",
    description="Parameters, launch file, launcher and bag recorder of the CTR stack.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ctr_record = ctr_bringup.record:main",
            "ctr_launch = ctr_bringup.launcher:main",
        ],
    },
)
