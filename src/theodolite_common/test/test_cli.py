"""The one-line failure contract shared by the command-line tools."""

from __future__ import annotations

import errno

import pytest

from theodolite_common.cli import doc_parser, one_line

DOC = """tool: does a thing.

Usage notes
that stay as written."""


def test_help_is_the_docstring_first_paragraph_then_the_rest():
    p = doc_parser("tool", DOC)
    assert p.description == "tool: does a thing."
    assert p.epilog == "Usage notes\nthat stay as written."
    assert doc_parser("tool", DOC, epilog=False).epilog is None


def test_a_listed_error_is_one_line_and_status_1(capsys):
    def fail():
        raise ValueError("bad input x")

    assert one_line("tool", fail) == 1
    err = capsys.readouterr().err
    assert err == "tool: bad input x\n"


def test_an_os_error_names_the_file(capsys):
    def fail():
        raise FileNotFoundError(errno.ENOENT, "No such file or directory", "/no/such")

    assert one_line("tool", fail, ()) == 1
    assert capsys.readouterr().err == "tool: /no/such: No such file or directory\n"


def test_an_unlisted_error_is_a_bug_and_propagates():
    def fail():
        raise KeyError("internal")

    with pytest.raises(KeyError):
        one_line("tool", fail)


def test_the_status_is_the_functions_and_none_is_success():
    assert one_line("tool", lambda: 3) == 3
    assert one_line("tool", lambda: None) == 0
