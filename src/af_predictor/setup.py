from setuptools import find_packages, setup

package_name = "af_predictor"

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
    description="Data sets from bags, the predictive network ensemble, training, evaluation, predictor node, replay.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["predictor_node = af_predictor.node:main"],
        "af.nodes": [
            "predictor = af_predictor.predictor_declaration:PREDICTOR",
        ],
        "af.commands": [
            "train = af_predictor.commands.train_model",
            "eval = af_predictor.commands.eval_model",
        ],
    },
)
