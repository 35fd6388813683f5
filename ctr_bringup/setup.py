from glob import glob

from setuptools import find_packages, setup

package_name = "ctr_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.json")),
    ],
    install_requires=["setuptools", "numpy", "pyyaml"],
    zip_safe=True,
    description="Bring-up of the ctr graph: parameter files, launcher, in-process graph, bench.",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "ctr_viewer = ctr_bringup.viewer_node:main",
        "ctr_estimator_controller = ctr_bringup.composed:main",
        "ctr_control_loop = ctr_bringup.control_loop:main"]},
)
