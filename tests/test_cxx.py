"""fmu_sources/cxx.py: C++ against the installed Pinocchio, with a content-hash cache."""

from __future__ import annotations

import ctypes

import pytest

from fmu_sources import cxx
from support import toolchain
from support.toolchain import ToolchainError

SOURCE = (
    '#include "answer.h"\nextern "C" __attribute__((visibility("default"))) int answer() '
    "{ return ANSWER; }\n"
)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(toolchain.CACHE_ENV, str(tmp_path / "cache"))
    return tmp_path / "cache" / "cxx"


def _sources(tmp_path, answer: int):
    (tmp_path / "answer.h").write_text(f"#define ANSWER {answer}\n")
    source = tmp_path / "answer.cpp"
    source.write_text(SOURCE)
    return [source]


def test_compiles_links_and_caches(tmp_path, cache, monkeypatch):
    sources = _sources(tmp_path, 42)
    cxx.compile_pinocchio_library(sources, tmp_path / "a.so")
    assert ctypes.CDLL(str(tmp_path / "a.so")).answer() == 42
    assert len(list(cache.glob("*.so"))) == 1

    def no_compiler(*args, **kwargs):
        raise AssertionError(f"compiler called on a cache hit: {args}")

    monkeypatch.setattr(toolchain.subprocess, "run", no_compiler)  # the version is cached already
    cxx.compile_pinocchio_library(sources, tmp_path / "b.so")
    assert (tmp_path / "b.so").read_bytes() == (tmp_path / "a.so").read_bytes()


def test_an_included_header_is_part_of_the_key(tmp_path, cache):
    sources = _sources(tmp_path, 42)
    key = cxx.cache_key(sources)
    _sources(tmp_path, 43)
    assert cxx.cache_key(sources) != key
    cxx.compile_pinocchio_library(sources, tmp_path / "c.so")
    assert ctypes.CDLL(str(tmp_path / "c.so")).answer() == 43


def test_a_compile_error_names_the_file_and_shows_the_compiler(tmp_path, cache):
    source = tmp_path / "broken.cpp"
    source.write_text("int f( {\n")
    with pytest.raises(ToolchainError, match=r"compiling broken.cpp failed:(.|\n)*error"):
        cxx.compile_pinocchio_library([source], tmp_path / "broken.so")
    assert not list(cache.glob("*.so*"))  # no library, no partial file


def test_a_missing_package_says_what_to_install():
    with pytest.raises(ToolchainError, match=r"Widgets not found .*pip install no-such-package"):
        cxx._find("no-such-package", "include/widgets.hpp", "Widgets", "no-such-package")


def test_a_missing_source_is_named(tmp_path, cache):
    with pytest.raises(ToolchainError, match="C\\+\\+ sources not found: .*nothing.cpp"):
        cxx.compile_pinocchio_library([tmp_path / "nothing.cpp"], tmp_path / "x.so")
