from setuptools import find_packages, setup

package_name = "ctr_estimator"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    package_data={package_name: ["data/*.yaml", "data/*/*.yaml"]},
    install_requires=["setuptools", "numpy", "pyyaml", "scipy", "tqdm"],
    zip_safe=True,
    description="PRB model, Cartesian stiffness, intrinsic force estimation, estimator node.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["ctr_estimator = ctr_estimator.estimator_node:main"]},
)
