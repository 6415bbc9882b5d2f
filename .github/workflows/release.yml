# Release: the wheels of every platform and the sdist, built with the standard
# maturin action (PyO3/maturin-action), then published to PyPI.
#
# It runs on a pushed version tag (v0.2.0, ...) and by hand (workflow_dispatch:
# the wheels are built and kept as the run's artifacts, nothing is published).
# Before tagging: update CHANGELOG.md and the version in Cargo.toml
# ([workspace.package]; the wheel takes it from there), see docs/development.md.
# Publishing uses PyPI's trusted publishing (this repository, this workflow
# and the environment `pypi` registered as a publisher of the `thelen`
# project on PyPI; no token is stored).
#
# What is built (abi3: one wheel per platform serves CPython >= 3.11):
#   Linux   x86_64, aarch64   manylinux2014 (glibc >= 2.17), in the manylinux containers
#   macOS   x86_64, arm64
#   Windows x64
#   sdist   (builds anywhere with Rust and a C compiler)
# Each native wheel is installed in a fresh environment and runs `thelen demo`
# (make wheel-check does more, on Linux, in the project's own CI: .ci/run).
# Started from `maturin generate-ci github` (maturin 1.16), trimmed to the above.
name: release

on:
  push:
    tags: ["v*"]
  workflow_dispatch:

permissions:
  contents: read

jobs:
  wheels:
    name: wheel ${{ matrix.os }} ${{ matrix.target }}
    runs-on: ${{ matrix.os }}
    strategy:
      fail-fast: false
      matrix:
        include:
          - { os: ubuntu-22.04, target: x86_64, manylinux: "2014", native: true }
          - { os: ubuntu-22.04, target: aarch64, manylinux: "2014", native: false }
          - { os: macos-15-intel, target: x86_64, native: true }
          - { os: macos-latest, target: aarch64, native: true }
          - { os: windows-latest, target: x64, native: true }
    steps:
      - uses: actions/checkout@v6
      - uses: actions/setup-python@v6
        with:
          python-version: "3.11"
      - name: Build the wheel
        uses: PyO3/maturin-action@v1
        with:
          target: ${{ matrix.target }}
          args: --release --out dist
          manylinux: ${{ matrix.manylinux || 'auto' }}
      - name: Install it and run the demo
        if: ${{ matrix.native }}
        shell: bash
        run: |
          python -m venv wheel-env
          bin=wheel-env/bin; [ -d wheel-env/Scripts ] && bin=wheel-env/Scripts
          "$bin/python" -m pip install dist/*.whl
          "$bin/thelen" demo
      - uses: actions/upload-artifact@v6
        with:
          name: wheel-${{ matrix.os }}-${{ matrix.target }}
          path: dist

  sdist:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v6
      - name: Build the sdist
        uses: PyO3/maturin-action@v1
        with:
          command: sdist
          args: --out dist
      - uses: actions/upload-artifact@v6
        with:
          name: sdist
          path: dist

  publish:
    name: publish to PyPI
    if: ${{ startsWith(github.ref, 'refs/tags/v') }}
    needs: [wheels, sdist]
    runs-on: ubuntu-latest
    environment: pypi
    permissions:
      id-token: write  # PyPI's trusted publishing
    steps:
      - uses: actions/download-artifact@v7
        with:
          path: dist
          merge-multiple: true
      - uses: pypa/gh-action-pypi-publish@release/v1
