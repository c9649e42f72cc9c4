"""ament_python package ctr_policy_node (colcon build, or pip install for the venv)."""

from setuptools import setup

PACKAGE_NAME = "ctr_policy_node"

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
    description="Tip-position controller node: a learned DDPG actor or a Jacobian baseline.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ctr_policy_node = ctr_policy_node.policy_node:main",
        ],
    },
)
