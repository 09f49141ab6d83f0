"""Builds the semmap Python client: the package in semmap/, plus the messages
and gRPC stubs generated from the checkout's proto/semmap/v1 into the build
(never committed).

Why generated at build time rather than shipped: generated code is tied to
the protobuf runtime it runs on (Debian's python3-protobuf pairs with
Debian's protoc), and built from the same proto/ as semmapd the client
cannot drift from the server. Needs protoc and grpc_python_plugin (Debian:
protobuf-compiler, protobuf-compiler-grpc; deploy/install-deps.sh installs
them). The version is semmapd's, read from the top-level CMakeLists.txt.
"""

import re
import shutil
import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
PROTO_ROOT = REPO / "proto"
PROTOS = ("types", "ingest", "query", "maps")


def semmap_version() -> str:
    cmake = REPO / "CMakeLists.txt"
    match = re.search(r"project\(semmap VERSION ([0-9][0-9.]*)", cmake.read_text()) if cmake.exists() else None
    if not match:
        raise SystemExit(f"cannot read semmap's version from {cmake}: build from a semmap checkout")
    return match.group(1)


def tool(name: str, package: str) -> str:
    path = shutil.which(name)
    if not path:
        raise SystemExit(f"{name} is needed to generate the gRPC stubs (Debian: apt-get install {package})")
    return path


class BuildWithStubs(build_py):
    """build_py, then the generated modules and semmap/_version.py."""

    def run(self) -> None:
        super().run()
        out = Path(self.build_lib)
        (out / "semmap" / "v1").mkdir(parents=True, exist_ok=True)
        subprocess.run(
            [
                tool("protoc", "protobuf-compiler"),
                f"--proto_path={PROTO_ROOT}",
                f"--python_out={out}",
                f"--pyi_out={out}",
                f"--grpc_python_out={out}",
                f"--plugin=protoc-gen-grpc_python={tool('grpc_python_plugin', 'protobuf-compiler-grpc')}",
                *(str(PROTO_ROOT / "semmap" / "v1" / f"{name}.proto") for name in PROTOS),
            ],
            check=True,
        )
        (out / "semmap" / "v1" / "__init__.py").write_text(
            '"""Messages and gRPC stubs generated from proto/semmap/v1 (do not edit)."""\n')
        (out / "semmap" / "_version.py").write_text(f'__version__ = "{semmap_version()}"  # semmapd\'s\n')


setup(
    name="semmap",
    version=semmap_version(),
    description="Python client of semmapd, the semantic object map server",
    long_description=(HERE / "README.md").read_text(),
    long_description_content_type="text/markdown",
    packages=["semmap"],
    package_data={"semmap": ["py.typed"]},
    python_requires=">=3.9",
    install_requires=["grpcio>=1.51", "protobuf>=4.21"],
    cmdclass={"build_py": BuildWithStubs},
)
