from setuptools import find_packages, setup

package_name = "af_core"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"af_core": ["data/*.xml", "data/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="AF mirror maintainers",
    maintainer_email="maintainers@af-mirror.org",
    description="Shared plumbing of the AF mirror system: loopback DDS, node start-up, topics, processes, af CLI.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["af = af_core.cli:main"],
        "af.commands": [
            "env = af_core.commands.env",
            "graph = af_core.commands.graph",
            "smoke = af_core.commands.smoke",
            "up = af_core.commands.up",
        ],
    },
)
