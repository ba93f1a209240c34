"""Source digests: they change with a file's content and not with the order files are given."""

from pathlib import Path

from mowm.provenance import machine, sources_digest


def test_digest_follows_content_not_order(tmp_path: Path) -> None:
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("x = 1\n")
    b.write_text("y = 2\n")
    first = sources_digest([a, b])
    assert first == sources_digest([b, a])
    assert len(first) == 16
    b.write_text("y = 3\n")
    assert sources_digest([a, b]) != first


def test_package_globs_cover_the_simulator() -> None:
    assert sources_digest(["sim/*.py"]) != sources_digest(["sim/env.py"])


def test_machine_names_cpu_and_kernels() -> None:
    import torch

    m = machine()
    assert set(m) == {"cpu", "cpu_capability", "torch"} and m["cpu"]
    assert m["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert m["torch"] == torch.__version__
