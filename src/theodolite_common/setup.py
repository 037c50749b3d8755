"""ament_python package theodolite_common: `pip install [-e] .` or colcon build it on its own.

It installs what `ros2 run` and ament_index_python look for (README "Running the nodes
by hand"). The same lines stand in every package's setup.py: each package builds from
its own folder and imports nothing from outside it; paths are relative to the current
directory, where pip and colcon (also --symlink-install, in a build folder) run it.
"""

from setuptools import find_packages, setup
from setuptools.command.editable_wheel import editable_wheel

PKG = "theodolite_common"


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
    package_data={PKG: ["fastdds_loop.xml"]},  # theodolite_common.dds
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PKG}"]),
        (f"share/{PKG}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    # `colcon test` runs pytest only for a package that declares it as a test extra
    extras_require={"test": ["pytest"]},
    zip_safe=False,
    maintainer="theodolite-servo maintainers",
    maintainer_email="maintainers@theodolite-servo.invalid",
    description="Shared parameter schema, units and ROS glue for the theodolite servo workspace.",
    license="Apache-2.0",
    cmdclass={"editable_wheel": EditableWheel},
)
