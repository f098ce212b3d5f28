"""The layers of the code: no import cycle, a short top level, and docs/architecture.md listing the very
import-linter contracts ``make test`` checks (``lint-imports``; pyproject.toml, ``[tool.importlinter]``).

Regenerate the doc's list with ``.venv/bin/python -m tests.test_layers``.
"""

from __future__ import annotations

import tomllib

import grimp

from tests.conftest import ROOT

PACKAGES = ("shared", "services", "swarmpath")
TOP_LEVEL_MODULES_AT_MOST = 8


def contracts_text() -> str:
    """The contracts of pyproject.toml as the markdown list the architecture doc shows."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    lines = []
    for c in config["contracts"]:
        if c["type"] == "forbidden":
            rule = f"{', '.join(f'`{s}`' for s in c['source_modules'])} never import " \
                   f"{', '.join(f'`{f}`' for f in c['forbidden_modules'])}"
        elif c["type"] == "independence":
            rule = f"{', '.join(f'`{s}`' for s in c['modules'])} import none of each other"
        else:  # layers, highest first: a layer may import those below it only
            rule = " over ".join(" \\| ".join(f"`{m.strip()}`" for m in layer.split("|")) for layer in c["layers"])
        lines.append(f"- **{c['name']}**: {rule}")
    return "\n".join(lines)


def test_no_module_imports_itself_round_a_cycle() -> None:
    graph = grimp.build_graph(*PACKAGES)
    ours = set(graph.modules)
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        path.append(module)
        for imported in sorted(graph.find_modules_directly_imported_by(module) & ours):
            if state.get(imported) == 1:
                cycles.append([*path[path.index(imported):], imported])
            elif imported not in state:
                visit(imported, path)
        path.pop()
        state[module] = 2

    for module in sorted(ours):
        if module not in state:
            visit(module, [])
    assert cycles == [], [" -> ".join(c) for c in cycles]


def test_the_tools_top_level_is_short() -> None:
    modules = sorted(p.name for p in (ROOT / "swarmpath").glob("*.py"))
    assert len(modules) <= TOP_LEVEL_MODULES_AT_MOST, modules


def test_the_architecture_doc_lists_the_contracts_make_test_checks() -> None:
    text = (ROOT / "docs" / "architecture.md").read_text()
    shown = text.split("<!-- layers -->\n", 1)[1].split("\n<!-- /layers -->", 1)[0]
    assert shown == contracts_text(), "regenerate it: .venv/bin/python -m tests.test_layers"


def test_every_backend_and_source_the_registries_name_is_there_and_run_offers_them_all() -> None:
    import argparse

    from services.mocap_bridge.motioncapture_source import TYPES
    from services.mocap_bridge.registry import SOURCES
    from services.radio_bridge.registry import BACKENDS, backend_factory
    from services.radio_bridge.sim_backend import MODELS
    from swarmpath.live.run import add_run_args

    assert all(callable(backend_factory(name)) for name in BACKENDS) and all(map(callable, SOURCES.values()))
    parser = argparse.ArgumentParser()
    add_run_args(parser)
    choices = {a.dest: tuple(a.choices) for a in parser._actions if a.choices}
    assert set(choices["backend"]) == set(BACKENDS) and choices["model"] == MODELS
    assert choices["mocap"] == ("sim", "ros2", *TYPES) and {"sim", "ros2", "motioncapture"} == set(SOURCES)


if __name__ == "__main__":
    print(contracts_text())
