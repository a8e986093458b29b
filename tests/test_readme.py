"""The README stays a page a newcomer reads in minutes, and says what the Makefile does."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")
MAKEFILE = (REPO / "Makefile").read_text(encoding="utf-8")


def test_the_readme_is_at_most_250_lines() -> None:
    assert len(README.splitlines()) <= 250  # the rest lives in docs/ (docs/benchmarks.md)


def test_the_readme_lists_the_debian_packages_the_makefile_installs() -> None:
    packages = re.search(r"^APT_PACKAGES := (.+)$", MAKEFILE, re.MULTILINE)
    assert packages
    listed = packages.group(1).split()
    flowing = " ".join(README.split())  # the README may wrap the list
    assert " ".join(listed) in flowing, f"the README should list: {' '.join(listed)}"


def test_every_make_target_the_readme_names_exists_and_make_help_lists_every_target() -> None:
    phony = re.search(r"^\.PHONY: (.+)$", MAKEFILE, re.MULTILINE)
    assert phony
    targets = set(phony.group(1).split())
    named = set(re.findall(r"`make ([a-z][a-z-]*)", README))
    assert named <= targets, f"the README names missing targets: {named - targets}"
    helped = set(re.findall(r'@echo "make ([a-z][a-z-]*)', MAKEFILE)) | {"help"}
    assert targets <= helped, f"`make help` does not list: {sorted(targets - helped)}"


def test_relative_links_of_the_readme_resolve() -> None:
    for target in re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", README):
        assert (REPO / target).exists(), f"README links to a missing {target}"
