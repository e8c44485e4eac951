from setuptools import find_packages, setup

package_name = "af_experiment"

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
    description="The thesis's experiment end to end: profiles, plans, stages through the live graph, the report.",
    license="Apache-2.0",
    entry_points={
        "af.commands": [
            "experiment = af_experiment.commands.experiment",
            "report = af_experiment.commands.report",
        ],
    },
)
