from setuptools import find_packages, setup

package_name = "af_perception"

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
    description="Observer RGB-D camera model and renderer, colour-blob detector, camera and detector nodes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "camera_node = af_perception.camera_node:main",
            "detector_node = af_perception.detector_node:main",
        ],
        "af.nodes": [
            "camera = af_perception.camera_declaration:CAMERA",
            "detector = af_perception.detector_declaration:DETECTOR",
        ],
        "af.commands": [
            "perceive = af_perception.commands.perceive",
            "perception-errors = af_perception.commands.perception_errors",
        ],
    },
)
