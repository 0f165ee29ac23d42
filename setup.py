"""Build script: the evorobotpy3 framework, the ready environments and the xdisc simulator.

``pip install -e .`` compiles every ``xdisc/*.pyx`` with Cython (no external C library).
"""

from pathlib import Path

import numpy as np
from Cython.Build import cythonize
from setuptools import Extension, find_packages, setup

HERE = Path(__file__).parent

extensions = [
    Extension(
        f"xdisc.{pyx.stem}",
        [str(pyx.relative_to(HERE))],
        include_dirs=[np.get_include(), "xdisc"],
        extra_compile_args=["-O3", "-ffp-contract=off"],
        define_macros=[("NPY_NO_DEPRECATED_API", "NPY_1_7_API_VERSION")],
    )
    for pyx in sorted((HERE / "xdisc").glob("*.pyx"))
]

setup(
    name="evorobotpy3",
    version="0.1.0",
    description="Evolution strategies for evolutionary robotics: CMA-ES, sNES, xNES (symmetric "
    "sampling, weight decay), OpenAI-ES, hill climbing; PyBullet locomotion and MarXbot swarms",
    long_description=(HERE / "README.md").read_text(encoding="utf-8")
    if (HERE / "README.md").exists() else "",
    long_description_content_type="text/markdown",
    python_requires=">=3.10",
    packages=[*find_packages(include=["evorobotpy3", "evorobotpy3.*", "environments", "xdisc"]),
              "evorobotpy3_commands"],
    # the command-line scripts of bin/, importable as evorobotpy3_commands.* once installed
    package_dir={"evorobotpy3_commands": "bin"},
    package_data={"environments": ["*.ini"],
                  "xdisc": ["*.pyx", "*.pxd", "README.md", "reference/ir_tables.npz"]},
    ext_modules=cythonize(extensions, language_level=3,
                          compiler_directives={"boundscheck": False, "wraparound": False,
                                               "cdivision": True, "initializedcheck": False}),
    install_requires=[
        "numpy>=1.26",
        "scipy>=1.11",
        "gymnasium>=1.0",
        "pybullet>=3.2.6",
        "matplotlib>=3.7",      # compare.py's figures, the swarm videos' frames
        "imageio>=2.31",        # videos (.gif); .mp4 needs the [video] extra
        "threadpoolctl>=3.1",   # one BLAS thread, the machine record of a run
    ],
    extras_require={
        # .mp4 videos (--video run.mp4): ffmpeg, about 165 MB
        "video": ["imageio-ffmpeg>=0.4"],
        # the renderer of Gymnasium's classic-control tasks (CartPole, Pendulum videos)
        "classic-control": ["pygame>=2.1.3"],
        # the peers the benches compare against (bench/cma_vs_pycma.py, bench/es_update.py,
        # bench/locomotion_env.py); bench/parallel.py also needs [mpi]
        "bench": ["cma>=3.3", "pybullet-envs-gymnasium==0.6.0"],
        # the tests check our numbers against these peers: pycma, pybullet-envs-gymnasium,
        # scikit-posthocs (Dunn's test), and run every video path
        "test": ["pytest>=7", "pytest-xdist>=3", "ruff>=0.5", "cma>=3.3",
                 "pybullet-envs-gymnasium==0.6.0", "pygame>=2.1.3", "scikit-posthocs>=0.9",
                 "imageio-ffmpeg>=0.4"],
        "mpi": ["mpi4py>=3.1", "mpich"],
    },
    # the commands on PATH, named after the project (python bin/NAME.py does the same)
    entry_points={"console_scripts": [
        f"evorobotpy3-{name} = evorobotpy3_commands.{name}:console"
        for name in ("es", "compare", "plotstat", "plotave", "transfer")]},
)
