from setuptools import find_packages, setup

package_name = "af_bag"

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
    description=(
        "rosbag2-compatible mcap bags (writer, reader, repair, recorder, replay, bag tools), the Foxglove bridge "
        "and the graph introspection commands."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder_node = af_bag.recorder_node:main",
            "foxglove_bridge = af_bag.foxglove_bridge:main",
        ],
        "af.nodes": [
            "foxglove = af_bag.foxglove_declaration:FOXGLOVE",
            "recorder = af_bag.recorder_declaration:RECORDER",
        ],
        "af.commands": [
            "bag = af_bag.commands.bag",
            "node = af_bag.commands.node",
            "record = af_bag.commands.record",
            "replay = af_bag.commands.replay",
            "topic = af_bag.commands.topic",
        ],
    },
)
