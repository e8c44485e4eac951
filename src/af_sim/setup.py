from setuptools import find_packages, setup

package_name = "af_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="AF mirror maintainers",
    maintainer_email="maintainers@af-mirror.org",
    description="pybullet world, TOROBO-like humanoid, parameterised action library, trial runner and sim node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["sim_node = af_sim.sim_node:main"],
        "af.nodes": [
            "sim = af_sim.sim_declaration:SIM",
        ],
        "af.commands": ["trial = af_sim.commands.trial"],
    },
)
