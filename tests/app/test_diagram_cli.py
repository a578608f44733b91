"""powerassist diagram: Graphviz pictures with the glue blocks folded into the edges."""

import os
import re

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    MatrixGain,
    Multiplexer,
    PassThrough,
)

from powerassist.app.cli import main
from powerassist.app.diagram_cli import (
    DIAGRAMS,
    STUDY_DIAGRAMS,
    diagram_dot,
    dot_available,
    load_diagram,
    render,
)
from powerassist.studies import STUDY_MODULES


def _needs_dot():
    if not dot_available():
        if os.environ.get("CI"):
            pytest.fail("Graphviz's dot is missing in CI: the Makefile's setup installs it")
        pytest.skip("Graphviz's dot is not installed (apt-get install graphviz)")


def _edges(dot: str) -> list[tuple[str, str, str]]:
    return [
        (a, b, lab or "")
        for a, b, lab in re.findall(r'^(\S+) -> (\S+?)(?: \[xlabel="([^"]*)"\])?;$', dot, re.M)
    ]


@pytest.fixture(scope="module")
def glue():
    """Two sources through a mux into [1, -2] (a sum) and through a mux/demux pair."""
    b = DiagramBuilder()
    a = b.AddNamedSystem("a", ConstantVectorSource([1.0]))
    c = b.AddNamedSystem("c", ConstantVectorSource([2.0, 3.0]))
    mux = b.AddNamedSystem("mux", Multiplexer([1, 1]))
    diff = b.AddNamedSystem("difference", MatrixGain(np.array([[1.0, -2.0]])))
    mux2 = b.AddNamedSystem("mux2", Multiplexer([1, 2]))
    demux = b.AddNamedSystem("demux", Demultiplexer([2, 1]))
    through = b.AddNamedSystem("through", PassThrough(2))
    b.Connect(a.get_output_port(), mux.get_input_port(0))
    b.Connect(demux.get_output_port(1), mux.get_input_port(1))  # = c[1]
    b.Connect(mux.get_output_port(0), diff.get_input_port())
    b.Connect(a.get_output_port(), mux2.get_input_port(0))
    b.Connect(c.get_output_port(), mux2.get_input_port(1))
    b.Connect(mux2.get_output_port(0), demux.get_input_port(0))
    b.Connect(demux.get_output_port(0), through.get_input_port())  # = (a, c[0])
    b.ExportOutput(diff.get_output_port(), "difference")
    b.ExportOutput(through.get_output_port(), "pair")
    d = b.Build()
    d.set_name("glue")
    return d


def test_routing_blocks_fold_into_labelled_edges(glue):
    dot = diagram_dot(glue, outputs=True)
    for name in ("Multiplexer", "Demultiplexer", "PassThrough", "mux2", "demux", "through"):
        assert name not in dot
    assert "rankdir=TB" in dot
    edges = _edges(dot)
    # the sum: a with +, c's element 1 (through mux2, demux, mux) with -2
    (sum_node,) = re.findall(r"^(\S+) \[shape=circle", dot, re.M)
    into_sum = sorted(lab for _, head, lab in edges if head == sum_node)
    assert into_sum == ["+", "−2[1]"], edges
    # the pair output: a into element 0, c's element 0 into element 1
    pair = sorted(lab for _, head, lab in edges if head.endswith("_out1"))
    assert pair == ["[0]→[1]", "→[0]"], edges
    assert 'label="Σ"' in dot and "difference" in dot


def test_fspac_door_picture_has_the_systems_and_two_sums():
    dot = diagram_dot(load_diagram("fspac_door"))
    for t in ("DoorPlant", "DoorEncoder", "VelocityEstimator", "DisturbanceObserver"):
        assert f"<B>{t}</B>" in dot
    assert dot.count('label="Σ"') == 2  # velocity_error = v_m - v_a; torque_reference
    assert "Multiplexer" not in dot and "MatrixGain" not in dot and "𝓣" not in dot
    assert dot.count("subgraph cluster_") == 2  # the loop and the controller


def test_depth_one_keeps_sub_diagrams_closed():
    dot = diagram_dot(load_diagram("fspac_door"), depth=1)
    assert dot.count("subgraph cluster_") == 1
    assert "DoorDrive" not in dot and "<B>Diagram</B>" in dot
    with pytest.raises(ValueError, match="depth must be >= 1"):
        diagram_dot(load_diagram("fspac_door"), depth=0)


@pytest.mark.parametrize("name", sorted(DIAGRAMS))
def test_every_registered_diagram_renders_to_svg(name, tmp_path):
    _needs_dot()
    path = render(load_diagram(name), tmp_path / f"{name}.svg")
    text = path.read_text()
    assert text.lstrip().startswith("<?xml") and "<svg" in text


def test_every_study_with_a_diagram_is_registered():
    assert set(STUDY_DIAGRAMS) <= set(STUDY_MODULES)
    assert set(STUDY_DIAGRAMS.values()) <= set(DIAGRAMS)


def test_cli_writes_png_and_reports_bad_names(tmp_path, capsys):
    _needs_dot()
    out = tmp_path / "arm.png"
    assert main(["diagram", "nlpdc_dynamic", "--png", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["diagram", "no_such_diagram"]) == 2
    assert "unknown diagram 'no_such_diagram'" in capsys.readouterr().err


def test_cli_takes_your_own_factory(tmp_path):
    out = tmp_path / "mine.dot"
    spec = "powerassist.app.diagram_cli:_static_max_force"
    assert main(["diagram", spec, "--dot", "--out", str(out)]) == 0
    assert "EndEffectorStatics" in out.read_text()
    assert main(["diagram", "powerassist.app.diagram_cli:nothing", "--dot"]) == 2


def test_many_unconnected_ports_are_counted_not_listed():
    from powerassist.diagrams import make_arm_diagram
    from powerassist.systems import MultibodyArmPlant

    dot = diagram_dot(make_arm_diagram("nlpdc", plant=MultibodyArmPlant()))
    assert "<B>MultibodyPlant</B>" in dot
    assert re.search(r"\+\d+ unconnected", dot)
    assert "geometry_query" not in dot  # an unconnected MultibodyPlant port, not listed
    assert ">actuation<" in dot and ">state<" in dot  # the connected ones are


def test_an_adder_is_a_summing_junction_without_drakes_generated_name():
    dot = diagram_dot(load_diagram("nonredundant"))
    assert dot.count('label="Σ"') == 1 and "<B>Adder</B>" not in dot and "@0000" not in dot
    assert dot.count('[xlabel="+"]') == 2  # saturated torque + disturbance torque
