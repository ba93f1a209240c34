"""Tests of mowm.registry: the Registry and the plugin imports."""

from __future__ import annotations

import pytest

from mowm.registry import Registry, import_plugins, package_modules


def test_register_get_names() -> None:
    reg: Registry[object] = Registry("widget")

    @reg.register("b")
    def b() -> int:
        return 2

    reg.register("a")(len)
    assert reg.get("b") is b and b() == 2  # the decorator returns the object unchanged
    assert reg.get("a") is len
    assert reg.names() == ["a", "b"]
    assert "a" in reg and "c" not in reg


def test_duplicate_name_rejected() -> None:
    reg: Registry[int] = Registry("widget")
    reg.register("x")(1)
    with pytest.raises(KeyError, match="widget 'x' is already registered"):
        reg.register("x")(2)
    assert reg.get("x") == 1


def test_unknown_name_lists_known() -> None:
    reg: Registry[int] = Registry("policy")
    reg.register("expert")(1)
    reg.register("random")(2)
    with pytest.raises(KeyError) as e:
        reg.get("oracle")
    msg = str(e.value)
    assert "unknown policy 'oracle'" in msg and "expert, random" in msg


def test_registries_are_independent() -> None:
    a: Registry[int] = Registry("a")
    b: Registry[int] = Registry("b")
    a.register("x")(1)
    assert "x" not in b and b.names() == []


def test_project_registries() -> None:
    from mowm.bench import BENCHMARKS, load_benchmarks
    from mowm.eval.policy import POLICIES

    assert "expert" in POLICIES
    assert "sim" in load_benchmarks() and BENCHMARKS.get("sim").name == "sim"


def test_import_plugins_refuses_a_missing_module() -> None:
    import_plugins(["mowm.registry"], "test")  # an existing module: fine
    with pytest.raises(ImportError, match="test module 'mowm.no_such_module' is listed"):
        import_plugins(["mowm.no_such_module"], "test")


def test_package_modules_lists_the_fusion_files() -> None:
    import mowm.policy.fusion as fusion

    mods = package_modules(fusion.__name__, fusion.__path__)
    assert "mowm.policy.fusion.concat" in mods and mods == sorted(mods)
    assert {m.rsplit(".", 1)[1] for m in mods} == set(fusion.FUSIONS.names())
