from setuptools import find_packages, setup

package_name = "ctr_graph"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools", "numpy"],
    zip_safe=True,
    description="ROS 2 runtime of the ctr nodes: topics, QoS, codecs, node runtime, row logs.",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
