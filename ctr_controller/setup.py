from setuptools import find_packages, setup

package_name = "ctr_controller"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    package_data={package_name: ["data/*.yaml", "data/*/*.yaml"]},
    install_requires=["setuptools", "matplotlib", "numpy", "tqdm"],
    zip_safe=True,
    description="Indirect hybrid force/position control, scenarios, safety, the controller node.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["ctr_controller = ctr_controller.controller_node:main"]},
)
