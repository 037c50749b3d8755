"""ament_python package pso_tuner: `pip install [-e] .` or colcon build it on its own.

It installs what `ros2 run` and ament_index_python look for (README "Running the nodes
by hand"). The same lines stand in every package's setup.py: each package builds from
its own folder and imports nothing from outside it; paths are relative to the current
directory, where pip and colcon (also --symlink-install, in a build folder) run it.
"""

from setuptools import find_packages, setup
from setuptools.command.editable_wheel import editable_wheel

PKG = "pso_tuner"


class EditableWheel(editable_wheel):
    """`pip install -e` with data_files too (https://github.com/pypa/setuptools/issues/3399):
    editable_wheel installs a category only if the distribution has ``has_<category>``,
    and distutils names it ``has_data_files``."""

    def run(self):
        self.distribution.has_data = self.distribution.has_data_files
        super().run()


setup(
    name=PKG,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PKG: ["scenarios/*.toml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PKG}"]),
        (f"share/{PKG}", ["package.xml"]),
        (f"lib/{PKG}", ["ros2_run/tuner"]),
    ],
    install_requires=["setuptools"],
    # `colcon test` runs pytest only for a package that declares it as a test extra
    extras_require={"test": ["pytest"]},
    zip_safe=False,
    maintainer="theodolite-servo maintainers",
    maintainer_email="maintainers@theodolite-servo.invalid",
    description=(
        "Batch closed-loop simulator, scenarios, PSO tuning, plant identification, loop "
        "analysis and the tuner node for the theodolite servo."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "theodolite-tuner = pso_tuner.tuner_node:main",
            "theodolite-demo = pso_tuner.demo:main",
            "theodolite-identify = pso_tuner.identify_tool:main",
            "theodolite-analyze = pso_tuner.analyze_tool:_main_safe",
            "theodolite-commission = pso_tuner.commission_tool:main",
        ]
    },
    cmdclass={"editable_wheel": EditableWheel},
)
