from setuptools import find_packages, setup

package_name = "af_frame"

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
    description="Action Frame and egocentric frame construction (pure numpy) and the transformer node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["transformer_node = af_frame.transformer_node:main"],
        "af.nodes": [
            "transformer = af_frame.transformer_declaration:TRANSFORMER",
        ],
    },
)
