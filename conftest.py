"""How `make test` spreads the suite over pytest-xdist workers (tools/run_tests.sh runs `-n 2 --dist loadgroup`).

Tests that share a module- or class-scoped fixture (one simulation or one running stack checked by several
tests) must run in the same worker, or the fixture is built once per worker. Each such set becomes one
`xdist_group`; every other test is scheduled on its own, so the long integration files spread over both
workers instead of one file holding a worker for minutes.
"""

from __future__ import annotations

import pytest

SHARED_SCOPES = ("module", "class")


def _shared_fixtures(item) -> set[str]:
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return set()
    return {name for name, defs in info.name2fixturedefs.items() if defs and defs[-1].scope in SHARED_SCOPES}


def _groups(items) -> dict[int, str]:
    """Item index -> group name, for the items linked to another item by a shared fixture of their module."""
    parent = list(range(len(items)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    first_user: dict[tuple[str, str], int] = {}
    for index, item in enumerate(items):
        for name in sorted(_shared_fixtures(item)):
            key = (str(item.path), name)
            if key in first_user:
                # The smaller index becomes the root: every worker, whatever its set order, names a group
                # after the same (first) item, or xdist sees different collections in its workers.
                a, b = root(index), root(first_user[key])
                parent[max(a, b)] = min(a, b)
            else:
                first_user[key] = index
    sizes: dict[int, int] = {}
    for index in range(len(items)):
        sizes[root(index)] = sizes.get(root(index), 0) + 1
    # No brackets in a group name: xdist splits the `@group` suffix off after the last "]".
    return {index: items[root(index)].nodeid.translate(str.maketrans("[]@", "()_"))
            for index in range(len(items)) if sizes[root(index)] > 1}


@pytest.hookimpl(wrapper=True)
def pytest_collection_modifyitems(config, items):
    # Marked before every other implementation runs: xdist's own turns the marks into the node ids'
    # `@group` suffix. In an xdist worker, `--dist loadgroup` shows as option.loadgroup.
    if getattr(config.option, "loadgroup", False):
        for index, group in _groups(items).items():
            items[index].add_marker(pytest.mark.xdist_group(name=group))
    return (yield)
