from setuptools import find_packages, setup

package_name = "ctr_tools"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools", "matplotlib", "numpy", "pyyaml", "rosbags", "scipy", "tqdm"],
    zip_safe=True,
    description="The ctr command line: verbs, topic and bag tools, benchmarks, reports.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["ctr = ctr_tools.cli:main"]},
)
