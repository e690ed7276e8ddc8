"""The one registry of agents and perception sources (``vsgm_bench.core.registry``)."""

import sys

import pytest

from vsgm_bench.agents import AGENTS, LEARNED_AGENTS
from vsgm_bench.agents.perception import PERCEPTION_SOURCES, OraclePerception, SGGPerception
from vsgm_bench.core.registry import NotRegisteredError, Registry


def test_a_decorated_class_is_registered_once():
    registry: Registry[type] = Registry("widget")

    @registry.register("plain")
    class Plain:
        pass

    assert registry["plain"] is Plain and "plain" in registry and list(registry) == ["plain"] and len(registry) == 1
    with pytest.raises(ValueError, match="widget 'plain' is already registered"):
        registry.register("plain")(Plain)


def test_an_entry_point_is_imported_at_its_first_lookup(tmp_path, monkeypatch):
    (tmp_path / "lazy_widgets.py").write_text("class Widget:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    registry: Registry[type] = Registry("widget")
    registry.register_entry_point("lazy", "lazy_widgets:Widget")
    assert "lazy" in registry and "lazy_widgets" not in sys.modules
    assert registry["lazy"].__name__ == "Widget" and "lazy_widgets" in sys.modules
    monkeypatch.delitem(sys.modules, "lazy_widgets")


@pytest.mark.parametrize("entry_point", ["lazy_widgets", "lazy_widgets:", ":Widget"])
def test_a_malformed_entry_point_is_refused(entry_point):
    with pytest.raises(ValueError, match=f"entry point '{entry_point}' of widget 'w' is not 'module:attribute'"):
        Registry("widget").register_entry_point("w", entry_point)


def test_an_unknown_name_is_a_value_error_naming_the_registered_ones():
    registry: Registry[int] = Registry("widget")
    registry.register("b")(2)
    registry.register("a")(1)
    with pytest.raises(ValueError, match=r"^unknown widget 'c'; registered: a, b$"):
        registry["c"]
    with pytest.raises(NotRegisteredError):
        registry["c"]
    assert registry.get("c") is None and registry.get("a") == 1


def test_assignment_replaces_an_entry_and_del_removes_it():
    registry: Registry[int] = Registry("widget")
    registry.register("a")(1)
    registry["a"] = 2
    assert registry["a"] == 2
    del registry["a"]
    assert "a" not in registry and len(registry) == 0


def test_agents_and_perception_sources_share_it():
    assert isinstance(AGENTS, Registry) and isinstance(PERCEPTION_SOURCES, Registry)
    assert set(LEARNED_AGENTS) <= set(AGENTS) and {"random", "expert", "skill-bc", "text-expert"} <= set(AGENTS)
    assert PERCEPTION_SOURCES["oracle"] is OraclePerception and PERCEPTION_SOURCES["sgg"] is SGGPerception
