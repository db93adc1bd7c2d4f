"""ament_python package pff_ros: programmable force fields for distributed manipulation."""

import os
from glob import glob

from setuptools import find_packages, setup

package_name = "pff_ros"


def config_files():
    """(install dir, files) pairs that mirror config/ under share/pff_ros/config."""
    out = {}
    for path in glob("config/**/*", recursive=True):
        if os.path.isfile(path):
            out.setdefault(os.path.join("share", package_name, os.path.dirname(path)), []).append(
                path
            )
    return sorted(out.items())


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "benchmarks"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.py"))),
        *config_files(),
        ("share/" + package_name + "/msg_docs", sorted(glob("msg_docs/*.json"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="pff_ros maintainers",
    maintainer_email="maintainers@pff-ros.invalid",
    description="Programmable force fields: plan, compile and execute sensorless field "
    "strategies.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "pff = pff_ros.cli:main",
            "planner_node = pff_ros.nodes.planner_node:main",
            "field_compiler_node = pff_ros.nodes.field_compiler_node:main",
            "array_sim_node = pff_ros.nodes.array_sim_node:main",
            "pff_bringup = pff_ros.nodes.bringup:main",
        ],
    },
)
