"""The model registry and the declared model interface: names, options, errors, the entry points' --model."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from spherekit.flow import (
    GMA,
    RAFT,
    DualViewFlowModel,
    FlowModel,
    IterativeFlowModel,
    ODDCMotionEncoder,
    PriorGMA,
    PriorRAFT,
    PriorSKFlow,
    SKFlow,
    SKODDCMotionEncoder,
    get_model,
    list_models,
    model_spec,
    prior_variant,
    register_model,
)
from spherekit.flow.blocks.update import BasicUpdateBlock

FLOW = Path(__file__).resolve().parents[2] / "spherekit" / "flow"


def test_registered_models_and_their_specs() -> None:
    assert {"raft", "prior-raft"} <= set(list_models()) and list_models() == sorted(list_models())
    raft, prior = model_spec("raft"), model_spec("prior-raft")
    assert raft.cls is RAFT and not raft.dual_view and "dropout" in raft.options
    assert prior.cls is PriorRAFT and prior.dual_view and "view" in prior.options
    assert raft.description and prior.description


@pytest.mark.parametrize(("name", "cls"), [("raft", RAFT), ("gma", GMA), ("skflow", SKFlow), ("prior-raft", PriorRAFT),
                                           ("prior-gma", PriorGMA), ("prior-skflow", PriorSKFlow)])
@pytest.mark.parametrize("geometry", ["spherical", "official"])
def test_get_model_builds_the_class(name: str, cls: type, geometry: str) -> None:
    model = get_model(name, geometry=geometry, mixed_precision=True)
    assert type(model) is cls and model.geometry.name == geometry and model.mixed_precision
    assert model.dual_view is name.startswith("prior-")


def test_get_model_errors() -> None:
    listed = "unknown model 'flownet'.*gma, (.*, )?prior-gma, prior-raft, prior-skflow, (.*, )?raft, skflow"
    with pytest.raises(ValueError, match=listed):
        get_model("flownet")
    with pytest.raises(TypeError, match=r"model 'raft' takes the options .*unknown \['view'\]"):
        get_model("raft", view="x45")
    with pytest.raises(ValueError, match="geometry must be one of"):
        get_model("raft", geometry="raft")


def test_register_model_validates_names_and_classes() -> None:
    for bad in ("RAFT", "prior_raft", "-raft", "raft-", "", "a b"):
        with pytest.raises(ValueError, match="lower case words joined by hyphens"):
            register_model(bad)
    with pytest.raises(TypeError, match="FlowModel subclass"):
        register_model("not-a-model")(torch.nn.Linear)

    class Other(IterativeFlowModel):
        pass

    with pytest.raises(ValueError, match="already registered"):
        register_model("raft")(Other)


def test_a_new_planar_model_runs_on_the_driver() -> None:
    """A model is its parts: a registered RAFT variant with a context attention works through get_model."""

    @register_model("test-raft-attention", description="RAFT whose update sees a context attention map")
    class AttentionRAFT(RAFT):
        def __init__(self, geometry="spherical", mixed_precision=False, dropout=0.0) -> None:
            super().__init__(geometry, mixed_precision, dropout)
            self.update_block = _AttentionBlock(self.hidden_dim, self.corr_levels, self.corr_radius)
            self.set_geometry(self.geometry)

        def context_attention(self, inp: torch.Tensor) -> torch.Tensor:
            return torch.sigmoid(inp.mean(1, keepdim=True))

    torch.manual_seed(0)
    model = get_model("test-raft-attention").eval()
    im = torch.rand(1, 3, 64, 64) * 255
    with torch.no_grad():
        _, up = model(im, im.roll(1, -1), iters=2, test_mode=True)
    assert up.shape == (1, 2, 64, 64) and torch.isfinite(up).all()
    assert model.update_block.seen == 2  # the attention reached every update
    assert "test-raft-attention" in list_models()


class _AttentionBlock(BasicUpdateBlock):
    seen = 0

    def update(self, net, inp, motion, attention=None):
        assert attention is not None and attention.shape[1] == 1
        type(self).seen += 1
        return super().update(net, inp * attention, motion)


def test_entry_points_resolve_models_through_the_registry() -> None:
    """train / evaluate / infer / loss / checkpoint never test a model's class."""
    files = [FLOW / "training" / f for f in ("loop.py", "evaluation.py", "loss.py", "checkpoint.py")] + [
        FLOW / "inference.py", *(FLOW.parent / "cli" / f for f in ("train.py", "evaluate.py", "flow.py", "_flow_args.py"))]
    for path in files:
        name = path.name
        tree = ast.parse(path.read_text())
        names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
        assert not names & {"RAFT", "PriorRAFT"}, name
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "isinstance":
                assert "RAFT" not in ast.unparse(node.args[1]), f"{name}: {ast.unparse(node)}"


def test_command_lines_take_any_registered_model(tmp_path, capsys) -> None:
    from spherekit.cli import flow as infer

    pil = pytest.importorskip("PIL.Image")
    import numpy as np

    img = np.random.default_rng(0).integers(0, 255, (64, 128, 3), dtype=np.uint8)
    pil.fromarray(img).save(tmp_path / "a.png")
    pil.fromarray(np.roll(img, 2, axis=1)).save(tmp_path / "b.png")
    base = [str(tmp_path / "a.png"), str(tmp_path / "b.png")]
    assert infer.main([*base, str(tmp_path / "f.flo"), "--model", "prior-raft", "--view", "y90", "--iters", "1",
                       "--device", "cpu"]) == 0
    capsys.readouterr()
    assert infer.main([*base, str(tmp_path / "g.flo"), "--model", "raft", "--view", "x45", "--device", "cpu"]) == 2
    assert "--view needs a dual-view model" in capsys.readouterr().err
    assert infer.main([*base, str(tmp_path / "g.flo"), "--model", "raft", "--orthogonal", str(tmp_path / "o.flo"),
                       "--device", "cpu"]) == 2
    assert "--orthogonal needs a dual-view model" in capsys.readouterr().err
    assert infer.main([*base, str(tmp_path / "g.flo"), "--model", "no-such-model"]) == 2
    assert "invalid choice: 'no-such-model'" in capsys.readouterr().err


def test_models_declare_the_interface() -> None:
    for name in list_models():
        cls = model_spec(name).cls
        assert issubclass(cls, FlowModel)
        assert callable(cls.official_geometry) and isinstance(cls.dual_view, bool)
    assert PriorRAFT.planar_transfer == ("ODDC.", "update_block.", "ODDC.encoder.") and RAFT.planar_transfer is None


@pytest.mark.parametrize("planar, prior", [(RAFT, PriorRAFT), (GMA, PriorGMA), (SKFlow, PriorSKFlow)])
def test_the_prior_variant_of_a_planar_model_is_its_registered_prior_model(planar, prior) -> None:
    """One declaration of the parts: prior_variant(X) builds X's PriOr model, the same state dict to the bit."""
    derived = prior_variant(planar)
    assert issubclass(derived, DualViewFlowModel) and derived.parts is planar.parts is prior.parts
    assert derived.__name__ == f"Prior{planar.__name__}" and derived.dual_view
    torch.manual_seed(0)
    want = prior().state_dict()
    torch.manual_seed(0)
    got = derived().state_dict()
    assert list(got) == list(want)
    assert all(torch.equal(got[k], want[k]) for k in want)


def test_prior_variant_registers_and_refuses_what_is_not_a_planar_model() -> None:
    cls = prior_variant(GMA, "test-prior-gma-copy", description="a copy of prior-gma")
    spec = model_spec("test-prior-gma-copy")
    assert spec.cls is cls and spec.dual_view and spec.description == "a copy of prior-gma"
    assert "view" in spec.options and "dropout" in spec.options
    for bad in (PriorRAFT, torch.nn.Linear, "raft"):
        with pytest.raises(TypeError, match="IterativeFlowModel subclass"):
            prior_variant(bad)


@pytest.mark.parametrize("encoder", [ODDCMotionEncoder(), SKODDCMotionEncoder()])
def test_the_dual_view_motion_encoders_compute_their_published_formulas(encoder) -> None:
    """The shared forward of DualViewMotionEncoder gives each encoder its own activations (ODDC: ReLU after every
    layer; the SKFlow version: GELU inside the cost and confidence pairs, nothing else)."""
    F = torch.nn.functional
    torch.manual_seed(1)
    h, w = 4, 8
    flow_a, flow_b = torch.randn(1, 2, h, w), torch.randn(1, 2, h, w)
    corr, conf_a, conf_b = torch.randn(1, 324, h, w), torch.randn(1, 4, h, w), torch.randn(1, 4, h, w)
    e = encoder
    if isinstance(e, SKODDCMotionEncoder):
        cor = e.convc2_A(F.gelu(e.convc1_A(corr)))
        fa, fb = e.convf2_A(e.convf1_A(flow_a)), e.convf2_B(e.convf1_B(flow_b))
        conf = e.conv_conf2(F.gelu(e.conv_conf1(torch.cat([conf_a, conf_b], 1))))
        out = e.conv_A(torch.cat([cor, fa, fb, conf], 1))
    else:
        cor = F.relu(e.convc2_A(F.relu(e.convc1_A(corr))))
        fa = F.relu(e.convf2_A(F.relu(e.convf1_A(flow_a))))
        fb = F.relu(e.convf2_B(F.relu(e.convf1_B(flow_b))))
        conf = F.relu(e.conv_conf2(F.relu(e.conv_conf1(torch.cat([conf_a, conf_b], 1)))))
        out = F.relu(e.conv_A(torch.cat([cor, fa, fb, conf], 1)))
    with torch.no_grad():
        assert torch.equal(e(flow_a, corr, conf_a, flow_b, conf_b), torch.cat([out, flow_a, flow_b], 1))
@pytest.mark.parametrize("name", ["raft", "prior-raft", "gma", "prior-gma", "skflow", "prior-skflow"])
@pytest.mark.parametrize("dropout", [-0.1, float("nan"), 1.0, 2, "0.1", True])
def test_out_of_range_options_are_rejected_at_construction(name, dropout) -> None:
    """Regression: get_model("raft", dropout=-0.1) and dropout=nan were accepted (and meant no dropout)."""
    with pytest.raises(ValueError, match=r"dropout must be a probability in \[0, 1\), got"):
        get_model(name, dropout=dropout)


@pytest.mark.parametrize("value", [1, "yes", None])
def test_mixed_precision_must_be_a_bool(value) -> None:
    with pytest.raises(TypeError, match="mixed_precision must be True or False"):
        get_model("raft", mixed_precision=value)


def test_valid_dropout_is_applied() -> None:
    model = get_model("raft", dropout=0.25)
    assert model.fnet.dropout.p == 0.25 and get_model("raft", dropout=0).fnet.dropout is None
