"""ament_python package theodolite_report: `pip install [-e] .` or colcon build it on its own.

Besides modules and console scripts it installs what upstream `ros2 run` and
ament_index_python look for: share/ament_index/resource_index/packages/<pkg>,
share/<pkg>/package.xml and, per node, lib/<pkg>/<exe> (from ros2_run/; it runs the
console script of the same prefix, as a wheel puts console scripts in bin/ only).
No nodes, so nothing in lib/<pkg>.

Every package's setup.py has these same lines (``EditableWheel`` and the data_files):
each package builds from its own folder, so nothing is imported from outside it, and
paths are relative to the current directory, where pip and colcon run this file
(colcon --symlink-install runs it in a build folder of symlinks to the sources).
"""

from setuptools import find_packages, setup
from setuptools.command.editable_wheel import editable_wheel

PKG = "theodolite_report"


class EditableWheel(editable_wheel):
    """`pip install -e` with data_files too (https://github.com/pypa/setuptools/issues/3399).

    editable_wheel installs a category only if the distribution has ``has_<category>``;
    distutils names it ``has_data_files``, so the data would be skipped. The alias puts
    the files in the wheel's ``.data`` directory, where pip installs (and uninstalls)
    them like any other file.
    """

    def run(self):
        self.distribution.has_data = self.distribution.has_data_files
        super().run()


setup(
    name=PKG,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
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
    description="The report that reproduces the paper's scenarios S1..S4 on the batch simulator.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "theodolite-reproduce = theodolite_report.reproduce:main",
            "theodolite-paper-plant = theodolite_report.paper_plant_page:main",
        ]
    },
    cmdclass={"editable_wheel": EditableWheel},
)
